# Publishes the leaderboard on every push to main: the committed records scored, every method run
# on the current held-out round of each track (maps drawn here from the maintainers' secret seed),
# those records scored too, and the site built with both and deployed to GitHub Pages.
#
# It is also who updates leaderboard/scores.json: nobody edits or commits it by hand, and a
# contribution's pull request never touches it (CONTRIBUTING.md). The public scores are made
# before any submission's code runs in this workflow, uploaded, and committed back to main by the
# job commit-scores when they differ from the committed file; that job runs no project code and
# is the only one that may write to the repository. A push made with the workflow's token starts
# no workflow, so this one does not run again on its own commit. Where branch protection forbids
# pushes to main, let github-actions[bot] bypass it for that job, or the committed file lags the
# site (the site is always built from fresh scores).
#
# The secret MRE_HELDOUT_SEED (Settings > Secrets and variables > Actions) is the current round's
# seed (docs/heldout.md). It reaches only the steps that build the held-out maps, through the
# environment, and no command prints it (GitHub masks it in logs as well). The held-out maps and
# records stay in $RUNNER_TEMP and are never uploaded: the Pages artifact is the site alone, which
# shows the held-out scores, never a held-out map or replay.
#
# Runner setting: contributed methods run with each robot's policy in a bubblewrap sandbox, which
# needs unprivileged user namespaces (see submissions.yml for the same step).
name: publish

on:
  push:
    branches: [main]

permissions:
  contents: read

concurrency:
  group: publish
  cancel-in-progress: false

jobs:
  build:
    runs-on: ubuntu-latest
    timeout-minutes: 120
    env:
      TRACKS: usar-v1
    steps:
      - uses: actions/checkout@v4
        with:
          persist-credentials: false

      - name: Name the folders outside the checkout (held-out maps and records, the site)
        run: |
          echo "HELDOUT=$RUNNER_TEMP/heldout" >> "$GITHUB_ENV"
          echo "HELDOUT_RECORDS=$RUNNER_TEMP/heldout-records" >> "$GITHUB_ENV"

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

      - name: Install (as .ci/run does)
        env:
          # A repository variable naming PyTorch's CPU-only wheel index (see submissions.yml).
          PYTORCH_CPU_INDEX: ${{ vars.PYTORCH_CPU_INDEX }}
        run: |
          python -m pip install --quiet --upgrade pip
          python -m pip install --quiet torch==2.13.0 \
            ${PYTORCH_CPU_INDEX:+--index-url "$PYTORCH_CPU_INDEX"}
          python -m pip install --quiet -e '.[dev]'

      - name: Score the committed records
        # The one command that writes the published scores file (without --out, `score` writes
        # out/scores.json, so nobody else's run changes a tracked file).
        run: mre-bench score submissions/ --out leaderboard/scores.json

      - name: Keep the scores for commit-scores (made before any submission's code has run)
        uses: actions/upload-artifact@v4
        with:
          name: scores
          path: leaderboard/scores.json
          if-no-files-found: error

      - name: Reproduce every revealed held-out round
        run: mre-bench heldout verify

      - name: Build the current held-out round of each track from the secret seed
        env:
          MRE_HELDOUT_SEED: ${{ secrets.MRE_HELDOUT_SEED }}
        run: |
          for track in $TRACKS; do
            mre-bench heldout build --track "$track" --out "$HELDOUT"
          done

      - name: Run every method on the held-out maps (contributed ones sandboxed)
        # A method that fails (heldout run reports it, runs the others and exits 1) must not stop
        # the others' publication: the failure is noted and reported as a warning once the site,
        # without that method's held-out score, is uploaded.
        run: |
          for track in $TRACKS; do
            mre-bench heldout run --track "$track" --datasets "$HELDOUT" \
              --records "$HELDOUT_RECORDS" --workers "$(nproc)" \
              || echo "HELDOUT_FAILED=a method's held-out run failed ($track)" >> "$GITHUB_ENV"
          done

      - name: Score the held-out records
        # The scores file is written before refusals (an incomplete record) exit 1: noted too.
        run: |
          mre-bench heldout score "$HELDOUT_RECORDS" --datasets "$HELDOUT" \
            --out "$RUNNER_TEMP/heldout-scores.json" \
            || echo "HELDOUT_FAILED=a held-out record was refused" >> "$GITHUB_ENV"

      - name: Build the site, held-out results beside the public ones
        run: mre-bench heldout site "$RUNNER_TEMP/heldout-scores.json" --out "$RUNNER_TEMP/site"

      - name: Check that the site holds neither the seed nor a held-out manifest
        env:
          MRE_HELDOUT_SEED: ${{ secrets.MRE_HELDOUT_SEED }}
        run: |
          if grep -rqsF -- "$MRE_HELDOUT_SEED" "$RUNNER_TEMP/site"; then
            echo "the site contains the held-out seed; not publishing" >&2; exit 1
          fi
          if find "$RUNNER_TEMP/site" -name manifest.json | grep -q .; then
            echo "the site contains a dataset manifest; not publishing" >&2; exit 1
          fi

      - uses: actions/upload-pages-artifact@v3
        with:
          path: ${{ runner.temp }}/site

      - name: Report a method whose held-out run or record failed (the site is uploaded)
        if: ${{ env.HELDOUT_FAILED != '' }}
        run: echo "::warning::$HELDOUT_FAILED; see the run and score steps"

  commit-scores:
    # Runs even when the held-out part of build fails: the public scores were uploaded first.
    needs: build
    if: ${{ !cancelled() }}
    runs-on: ubuntu-latest
    permissions:
      contents: write
    steps:
      - name: Check out the commit that was scored
        uses: actions/checkout@v4

      - name: Take the fresh scores
        uses: actions/download-artifact@v4
        with:
          name: scores
          path: leaderboard

      - name: Commit leaderboard/scores.json when it changed
        run: |
          if git diff --quiet -- leaderboard/scores.json; then
            echo "leaderboard/scores.json is current"; exit 0
          fi
          git config user.name "github-actions[bot]"
          git config user.email "41898282+github-actions[bot]@users.noreply.github.com"
          git commit -m "leaderboard: scores of ${GITHUB_SHA::12}" -- leaderboard/scores.json
          # Only onto the commit that was scored: if main has moved on, that push's own run
          # scores everything again and commits instead.
          if ! git push origin "HEAD:refs/heads/main"; then
            git fetch --quiet origin main
            if [ "$(git rev-parse FETCH_HEAD)" = "$GITHUB_SHA" ]; then
              echo "::error::could not push leaderboard/scores.json to main (branch protection?)"
              exit 1
            fi
            echo "::notice::main moved on since ${GITHUB_SHA::12}; its own run commits the scores"
          fi

  deploy:
    needs: build
    runs-on: ubuntu-latest
    permissions:
      pages: write
      id-token: write
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
