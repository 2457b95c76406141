# The pull-request check of contributed methods: every submission folder a pull request changes
# passes `mre-bench check`, and every run record it carries replays identically, each episode
# with each policy in a process of its own. The same command runs locally:
#   python -m benchmark.harness.pr_check --base origin/main
name: submissions

on:
  pull_request:
    paths:
      - "submissions/**"
      - "baselines/**"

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
      - name: Check out, with the full history (the base branch is diffed against)
        uses: actions/checkout@v4
        with:
          fetch-depth: 0

      - name: Set up Python 3.11
        uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install
        run: pip install torch==2.13.0 && pip install -e '.[dev]'

      - name: Check the changed submissions and replay their run records
        run: python -m benchmark.harness.pr_check --base "origin/${{ github.base_ref }}"
