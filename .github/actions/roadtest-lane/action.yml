# The CI fast lane as a step: build roadtest (cached), drive a policy on the lane and fail
# on a regression against the committed baseline (.ci/lane; docs/evaluation.md,
# "The CI lane"). Runs in a checkout of roadtest that holds the policy to test.
name: roadtest CI lane
description: Drive a driving policy on roadtest's CI lane and fail on a regression against a committed baseline.
inputs:
  policy:
    description: "bundled, expert, an .onnx file or a policy.toml manifest"
    default: bundled
  baseline:
    description: A committed run of the lane to compare with
    default: results/ci-bundled
  max-regression:
    description: "METRIC=DELTA for roadtest compare --max-regression"
    default: recovery_rate=0.05
  jobs:
    description: Worker threads
    default: "2"
runs:
  using: composite
  steps:
    - name: Cache the build
      uses: actions/cache@v4
      with:
        path: |
          ~/.cargo/registry/index/
          ~/.cargo/registry/cache/
          ~/.cargo/git/db/
          target/
        key: roadtest-${{ runner.os }}-${{ hashFiles('Cargo.lock') }}-${{ hashFiles('**/*.rs', 'scenarios/**', 'policies/**') }}
        restore-keys: |
          roadtest-${{ runner.os }}-${{ hashFiles('Cargo.lock') }}-
          roadtest-${{ runner.os }}-
    - name: Build roadtest
      shell: bash
      run: cargo build --release --locked
    - name: Run the lane
      shell: bash
      env:
        POLICY: ${{ inputs.policy }}
        BASELINE: ${{ inputs.baseline }}
        MAX_REGRESSION: ${{ inputs.max-regression }}
        JOBS: ${{ inputs.jobs }}
      run: bash .ci/lane target/release/roadtest
    - name: Comparison in the job summary
      if: always()
      shell: bash
      run: cat runs/ci-lane/compare.md >> "$GITHUB_STEP_SUMMARY" 2>/dev/null || true
