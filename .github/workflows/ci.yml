# The lane on every push and pull request (minutes), and the full checks (.ci/run: fmt,
# clippy, docs, the tests, the Slurm recipe).
name: ci
on:
  push:
  pull_request:
jobs:
  lane:
    runs-on: ubuntu-latest
    timeout-minutes: 45
    steps:
      - uses: actions/checkout@v4
      - uses: ./.github/actions/roadtest-lane
  tests:
    runs-on: ubuntu-latest
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - uses: actions/cache@v4
        with:
          path: |
            ~/.cargo/registry/index/
            ~/.cargo/registry/cache/
            ~/.cargo/git/db/
            target/
          key: tests-${{ runner.os }}-${{ hashFiles('Cargo.lock') }}-${{ hashFiles('**/*.rs') }}
          restore-keys: |
            tests-${{ runner.os }}-${{ hashFiles('Cargo.lock') }}-
      - run: bash .ci/run
