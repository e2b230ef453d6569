#!/bin/sh
# Regenerate the committed example reports: the paper's two experiments and the Panda log.
#
#   sh reports/regenerate.sh            (from anywhere; needs `pip install -e '.[dev,urdf]'`)
#
# reports/examples/<log>.html, .events.json          every scheme, the tool's defaults
# reports/examples/<log>.screenshot.png              the top of the page at 1280 px wide
#                                                    (headless Chromium; skipped without it)
# reports/examples/paper-settings/<exp>.html         the same logs with the paper's
#                                                    settings as they stand
#                                                    (reports/examples/paper-settings.toml)
# `fdi-replay LOG --report` itself writes reports/<stem>.html (not committed).
set -eu
cd "$(dirname "$0")/.."
out=reports/examples
for exp in experiment1 experiment2; do
    log="sample_logs/$exp.mcap"
    if [ ! -f "$log" ]; then
        echo "missing $log: run 'python -m fdi_replay.sim.samples sample_logs/' first" >&2
        exit 2
    fi
    python -m fdi_replay "$log" --scheme all --format html,json --out "$out" --quiet
    python -m fdi_replay "$log" --config "$out/paper-settings.toml" --format html \
        --out "$out/paper-settings" --quiet
    echo "reports for $log written"
done
# the 7-joint Panda with the settings of sample_logs/panda_faults.expected.json
python -m fdi_replay sample_logs/panda_faults.mcap --robot panda --gamma 1e-05 \
    --threshold 2,2,2,2,0.5,0.5,0.5 --scheme nominal,adapt-detect --format html,json \
    --out "$out" --quiet
echo "report for sample_logs/panda_faults.mcap written"
if command -v chromium >/dev/null 2>&1; then
    for name in experiment1 experiment2 panda_faults; do
        python -m fdi_replay.cli.screenshot "$out/$name.html" "$out/$name.screenshot.png" \
            --width 1280 --height 900
    done
    echo "screenshots written"
else
    echo "no chromium: screenshots not taken (apt-get install chromium)" >&2
fi
