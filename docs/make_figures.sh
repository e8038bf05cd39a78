#!/usr/bin/env bash
# Regenerate every picture in docs/images/ — the only command that writes into docs/ (`make
# docs-figures`). Data goes to $WORK (default /tmp/simmees-doc-figures); a rerun reuses it
# (generation is resumable). About 25 min on 2 cores; needs chromium + chromedriver + selenium
# for the viewer screenshot (`make system-deps`, `pip install -e '.[dev]'`).
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${WORK:-/tmp/simmees-doc-figures}
SIMMEES=${SIMMEES:-simmees}
IMG=docs/images
mkdir -p "$WORK" "$IMG"

# docs/quickstart.md §2-4: the 60-scene suction dataset, its statistics and one frame
cat > "$WORK/suction.toml" <<'TOML'
preset = "demo"
end_effectors = ["suction_15mm"]
[scene]
min_objects = 1
max_objects = 8
[frames]
frames_per_scene = 4
[frames.camera]
width = 320
height = 240
[candidates]
suction_points_per_object = 60
TOML
$SIMMEES -q generate --config "$WORK/suction.toml" --out "$WORK/suction" --scenes 60 --workers 2
$SIMMEES stats "$WORK/suction" --plot "$IMG/quickstart_stats.png"
$SIMMEES show "$WORK/suction" --scene 4 --frame 1 --end-effector suction_15mm \
    --out "$IMG/quickstart_show.png"

# docs/viewer.md: one 20-object scene with all four end effectors, in headless Chromium
cat > "$WORK/viewer.toml" <<'TOML'
preset = "demo"
[scene]
min_objects = 20
max_objects = 20
[frames]
frames_per_scene = 1
TOML
$SIMMEES -q generate --config "$WORK/viewer.toml" --out "$WORK/viewer" --scenes 1 --workers 1
$SIMMEES view "$WORK/viewer" --scene 0 --frame 0 --out "$WORK/viewer.html" \
    --screenshot "$IMG/viewer.png" --click

# docs/viewer.md: the heuristic baseline's suction predictions on that frame, by its verdicts
$SIMMEES -q baseline heuristic --data "$WORK/viewer" --split all \
    --end-effectors fetch,suction_15mm --out "$WORK/viewer_heuristic"
$SIMMEES -q evaluate "$WORK/viewer_heuristic" --data "$WORK/viewer" --split all \
    --method heuristic --out "$WORK/viewer_heuristic.json" --workers 2
$SIMMEES view "$WORK/viewer" --scene 0 --frame 0 --pred "$WORK/viewer_heuristic" \
    --results "$WORK/viewer_heuristic.json" --end-effector suction_15mm \
    --out "$WORK/viewer_pred.html" --screenshot "$IMG/viewer_pred.png" --click

# docs/corner_cases.md: the paper's Fig. 6 cases with both seal models
$SIMMEES corner-cases --out "$IMG"
