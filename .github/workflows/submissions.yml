# The pull-request check of contributed methods, two jobs (CONTRIBUTING.md):
#
# check: the one submission folder a pull request changes passes the conformance check, every
#   run record it carries replays identically with each robot's policy in a bubblewrap sandbox,
#   and nothing outside submissions/<name>/ changes; the folder's lint, format and types and its
#   records' protocol are checked before any of its code runs. The same command runs locally,
#   in a clone whose working tree is the commit the pull request holds:
#     mre-bench pr-check
# main-tests: once `check` passes, main's own CI (.ci/run: lint, format, type check, the whole
#   test suite) on the merge of the pull request into the base branch, so that what would turn
#   main red after the merge (unformatted code, an import from outside benchmark.api, a record
#   `score` refuses) fails here instead. It runs the pull request's code as main's CI will after
#   the merge, with a read-only token and no secrets: it says whether main stays green, never
#   whether the code may be trusted (that is `check`'s sandboxed verdict).
#
# Scores and the site are not part of a pull request: after the merge, the publishing workflow
# (publish.yml) scores every record, commits leaderboard/scores.json when it changed, and deploys
# the site.
#
# It runs on pull requests touching submissions/**. A change to baselines/, benchmark/, the
# leaderboard or the docs alone is a maintainer's: people review it, this check does not pass it
# (and a submission's pull request that also changes any of them is refused, path by path).
#
# The checker is the base branch's own code, checked out apart from the pull request: a pull
# request cannot change the code that judges it. The submission's code runs only in the sandbox.
#
# Runner setting: bubblewrap needs unprivileged user namespaces. On Ubuntu 23.10+ / 24.04 runners
# (ubuntu-latest) AppArmor restricts them; the step below lifts that restriction for this job:
#   sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0
# A self-hosted runner needs the same, and `bwrap` installed.
name: submissions

on:
  pull_request:
    paths:
      - "submissions/**"

permissions:
  contents: read

concurrency:
  group: submissions-${{ github.event.pull_request.number }}
  cancel-in-progress: true

jobs:
  check:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - name: Check out the pull request, with the full history (the base branch is diffed)
        uses: actions/checkout@v4
        with:
          path: pr
          fetch-depth: 0
          persist-credentials: false

      - name: Check out the checker, from the base branch
        uses: actions/checkout@v4
        with:
          path: trusted
          ref: ${{ github.event.pull_request.base.sha }}
          persist-credentials: false

      - name: Install bubblewrap and allow its user namespaces
        run: |
          sudo apt-get update
          sudo apt-get install -y bubblewrap
          # Ubuntu 23.10+ only; older runners have no such restriction (nor the setting).
          if sysctl -n kernel.apparmor_restrict_unprivileged_userns >/dev/null 2>&1; then
            sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0
          fi
          bwrap --ro-bind / / true  # fails here, naming the cause, if the sandbox cannot start

      - name: Set up Python 3.11
        uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install the checker
        working-directory: trusted
        env:
          # A repository variable naming PyTorch's CPU-only wheel index; unset, pip's default
          # index serves the CUDA build (several GB), which works too.
          PYTORCH_CPU_INDEX: ${{ vars.PYTORCH_CPU_INDEX }}
        run: |
          pip install torch==2.13.0 ${PYTORCH_CPU_INDEX:+--index-url "$PYTORCH_CPU_INDEX"}
          pip install -e '.[dev]'

      - name: Check the changed submission and replay its run records in the sandbox
        # From the checker's folder: `mre-bench` is the base branch's installed package, never
        # the pull request's.
        working-directory: trusted
        run: mre-bench pr-check --base "origin/${{ github.base_ref }}" --repo ../pr

  main-tests:
    needs: check
    runs-on: ubuntu-latest
    timeout-minutes: 90
    steps:
      - name: Check out the merge of the pull request into the base branch (what main becomes)
        uses: actions/checkout@v4
        with:
          persist-credentials: false

      - name: Install bubblewrap and allow its user namespaces
        run: |
          sudo apt-get update
          sudo apt-get install -y bubblewrap
          if sysctl -n kernel.apparmor_restrict_unprivileged_userns >/dev/null 2>&1; then
            sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0
          fi
          bwrap --ro-bind / / true

      - name: Set up Python 3.11
        uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Main's CI, on the merge (the README's install and test command)
        env:
          PYTORCH_CPU_INDEX: ${{ vars.PYTORCH_CPU_INDEX }}
        run: .ci/run
