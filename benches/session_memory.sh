#!/usr/bin/env bash
# Peak RSS (GNU time's %M) of the whole-session readers, `recognize posture` and
# `calibrate tracker-camera --session`, on a 1-minute and a 10-minute wand session of the
# default emulated set (both cameras), so memory can be compared across session lengths.
#
#   cargo build --release && benches/session_memory.sh            # about 12 min (recording)
#   OLD=path/to/other/graspdb benches/session_memory.sh           # the same runs with another binary
#   OUT=DIR keeps the recordings there (a second run reuses them)
#
# Needs /usr/bin/time and the UCI skin and hand-silhouette data sets (README, "Data sets").
set -euo pipefail
new=${NEW:-target/release/graspdb}
old=${OLD:-}
out=${OUT:-$(mktemp -d)}
sets=${GRASPDB_DATA_SETS:-../shared/data}
d="$out/data"
mkdir -p "$d"
json() { python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])' "$1" "$2"; }
for secs in 60 600; do
    if [ ! -s "$out/rec_$secs.json" ]; then
        "$new" --data-dir "$d" --json record --scenario membench --subject m01 --label scene=wand \
            --label wand_positions=15 --duration "${secs}s" > "$out/rec_$secs.json"
    fi
done
awk 'NR % 40 == 1' "$sets/skin-uci/Skin_NonSkin.txt" > "$out/pixels.txt"
"$new" --data-dir "$d" --json train skin --pixels "$out/pixels.txt" > "$out/skin.json"
"$new" --data-dir "$d" --json train posture --silhouettes-pbm "$sets/hand-silhouettes-stes" --per-class 10 \
    > "$out/posture.json"
model=$(json "$out/posture.json" model)
for secs in 60 600; do
    session=$(json "$out/rec_$secs.json" session)
    for bin in "$new" $old; do
        tag=new
        [ "$bin" = "$new" ] || tag=old
        /usr/bin/time -f "%M KiB %e s" -o "$out/t_${tag}_posture_$secs" "$bin" --data-dir "$d" --json \
            recognize posture "$session" --model "$model" --every 30 --no-derived > /dev/null
        /usr/bin/time -f "%M KiB %e s" -o "$out/t_${tag}_calib_$secs" "$bin" --data-dir "$d" --json \
            calibrate tracker-camera --session "$session" --dry-run > "$out/calib_${tag}_$secs.json"
        echo "$secs s session ($(du -h "$d"/sessions/*/*/"$session".mcap | cut -f1)), $tag binary:" \
            "recognize posture $(cat "$out/t_${tag}_posture_$secs"), calibration $(cat "$out/t_${tag}_calib_$secs")"
    done
done
