#!/bin/sh
# Regenerate the committed reports of the paper's two experiments from the sample logs.
#
#   sh reports/regenerate.sh            (from anywhere; needs `pip install -e .`)
#
# reports/<exp>.html, .events.json, .*.png   every scheme with the tool's defaults
# reports/paper-settings/<exp>.*             the same logs with the paper's settings as
#                                            they stand (reports/paper-settings.toml)
set -eu
cd "$(dirname "$0")/.."
for exp in experiment1 experiment2; do
    log="sample_logs/$exp.mcap"
    if [ ! -f "$log" ]; then
        echo "missing $log: run 'python -m fdi_replay.sim.samples sample_logs/' first" >&2
        exit 2
    fi
    python -m fdi_replay "$log" --scheme all --format html,png,json --out reports --quiet
    python -m fdi_replay "$log" --config reports/paper-settings.toml --format html \
        --out reports/paper-settings --quiet
    echo "reports for $log written"
done
