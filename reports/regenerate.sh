#!/bin/sh
# Regenerate the committed example reports of the paper's two experiments.
#
#   sh reports/regenerate.sh            (from anywhere; needs `pip install -e .`)
#
# reports/examples/<exp>.html, .events.json, .*.png   every scheme, the tool's defaults
# reports/examples/paper-settings/<exp>.html          the same logs with the paper's
#                                                     settings as they stand
#                                                     (reports/examples/paper-settings.toml)
# `fdi-replay LOG --report` itself writes reports/<stem>.html (not committed).
set -eu
cd "$(dirname "$0")/.."
for exp in experiment1 experiment2; do
    log="sample_logs/$exp.mcap"
    if [ ! -f "$log" ]; then
        echo "missing $log: run 'python -m fdi_replay.sim.samples sample_logs/' first" >&2
        exit 2
    fi
    python -m fdi_replay "$log" --scheme all --format html,png,json --out reports/examples --quiet
    python -m fdi_replay "$log" --config reports/examples/paper-settings.toml --format html \
        --out reports/examples/paper-settings --quiet
    echo "reports for $log written"
done
