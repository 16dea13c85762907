#!/usr/bin/env bash
# Long runs of the parser properties (issue 17): each input format ("parser") gets
# SECONDS of wall time, spread round-robin over its properties; PARALLEL formats run at
# once. Every run of a property gets its own PROPTEST_RNG_SEED (logged), so a run that
# aborts or is killed can be replayed exactly:
#   PROPTEST_RNG_SEED=S PINNA_FUZZ_CASES=N <binary> --exact <property>
# Each run's peak resident size is logged too (it covers libhdf5's own allocations,
# which the in-process allocation meter does not see).
#
#   scripts/fuzz_campaign.sh [SECONDS=600] [PARALLEL=2] [LOG=fuzz_campaign.tsv] [FORMATS...]
#
# Output: LOG with a row per run (format, property, seed, cases, exit code, seconds,
# peak KB) and a summary per format on stdout. Failures proptest finds are also saved
# in the crates' proptest-regressions files and replayed by `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-600}
par=${2:-2}
log=${3:-fuzz_campaign.tsv}
shift $(($# < 3 ? $# : 3))

# The test binaries (dev profile, as CI builds them).
bins=$(
    {
        cargo test -p deform --test fuzz_parsers --no-run --message-format=json
        cargo test -p acoustics --test fuzz_readers --no-run --message-format=json
        cargo test -p pinna --bin pinna --no-run --message-format=json
    } 2>/dev/null | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["profile"]["test"]:
        print(m["target"]["name"], m["executable"])'
) || {
    echo "fuzz_campaign: building the test binaries failed; run the three cargo test --no-run commands of this script to see why" >&2
    exit 1
}
bin() { awk -v n="$1" '$1 == n { print $2 }' <<<"$bins"; }
D=$(bin fuzz_parsers)
A=$(bin fuzz_readers)
C=$(bin pinna)
[[ -x $D && -x $A && -x $C ]] || {
    echo "fuzz_campaign: test binaries not found" >&2
    exit 1
}
# Private copies, so a rebuild during the campaign does not swap a binary mid-run.
keep=$(mktemp -d)
trap 'rm -rf "$keep"' EXIT
cp "$D" "$keep/fuzz_parsers" && D=$keep/fuzz_parsers
cp "$A" "$keep/fuzz_readers" && A=$keep/fuzz_readers
cp "$C" "$keep/pinna" && C=$keep/pinna
P=pipeline::fuzz_tests::

# format → "binary:property" list
declare -A props=(
    [csv]="$D:observations_csv_gives_a_value_or_an_error $D:dltdv_xypts_gives_a_value_or_an_error $D:deeplabcut_csv_gives_a_value_or_an_error $D:dlt_coefficients_give_a_value_or_an_error $C:${P}correspondence_csv_gives_a_value_or_an_error $C:${P}ks_sample_gives_a_value_or_an_error"
    [json]="$D:calibration_json_gives_a_value_or_an_error $D:slice_sidecar_json_gives_a_value_or_an_error $C:${P}summary_json_gives_a_value_or_an_error"
    [toml]="$C:${P}cycle_toml_gives_a_value_or_an_error"
    [nrrd]="$D:nrrd_mutations_give_a_value_or_an_error $D:nrrd_hostile_headers_give_a_value_or_an_error"
    [stl]="$D:stl_mutations_give_a_value_or_an_error $D:voxelize_takes_any_coordinates"
    [ply]="$D:ply_mutations_give_a_value_or_an_error $D:ply_hostile_headers_give_a_value_or_an_error"
    [obj]="$D:obj_mutations_give_a_value_or_an_error $D:obj_hostile_lines_give_a_value_or_an_error"
    [hdf5]="$D:hdf5_volume_shapes_and_attributes_give_a_value_or_an_error $D:mesh_hdf5_rewrites_give_a_value_or_an_error $A:sofa_rewrites_give_a_value_or_an_error $A:plain_hdf5_rewrites_give_a_value_or_an_error $A:solution_rewrites_give_a_value_or_an_error"
    [dicom]="$D:dicom_mutations_give_a_value_or_an_error"
)
formats=("$@")
[[ ${#formats[@]} -gt 0 ]] || formats=(csv json toml nrrd stl ply obj hdf5 dicom)

# One format: round-robin over its properties until SECONDS have passed. Each run's
# case count adapts so that a run takes about 20 s.
campaign() {
    local fmt=$1 end=$((SECONDS + secs)) seed=$((RANDOM * 32768 + RANDOM))
    declare -A chunk
    while ((SECONDS < end)); do
        for bp in ${props[$fmt]}; do
            ((SECONDS < end)) || break
            local b=${bp%%:*} p=${bp#*:}
            local n=${chunk[$p]:-64} t0=$SECONDS rc=0
            seed=$((seed + 1))
            local tf
            tf=$(mktemp)
            PROPTEST_RNG_SEED=$seed PINNA_FUZZ_CASES=$n CI=true \
                /usr/bin/time -f "%e %M" -o "$tf" \
                timeout $((end - SECONDS + 60)) "$b" --exact "$p" --test-threads 1 -q \
                >"$tf.out" 2>&1 || rc=$?
            read -r wall kb < <(tail -n 1 "$tf") || { wall=?; kb=?; }
            printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$fmt" "${p#"$P"}" "$seed" "$n" "$rc" "$wall" "$kb" >>"$log"
            if ((rc != 0)); then
                cp "$tf.out" "$log.$fmt.$seed.out"
            fi
            rm -f "$tf" "$tf.out"
            # Aim at ≈ 20 s a run.
            local dt=$((SECONDS - t0))
            if ((dt < 10)); then chunk[$p]=$((n * 2)); elif ((dt > 40 && n > 16)); then chunk[$p]=$((n / 2)); fi
        done
    done
}

printf 'format\tproperty\tseed\tcases\texit\tseconds\tpeak_kb\n' >"$log"
for fmt in "${formats[@]}"; do
    [[ -n ${props[$fmt]:-} ]] || {
        echo "fuzz_campaign: unknown format '$fmt'; known: ${!props[*]}" >&2
        exit 2
    }
    while (($(jobs -rp | wc -l) >= par)); do wait -n; done
    echo "$(date -u +%H:%M:%S) $fmt: $secs s" >&2
    campaign "$fmt" &
done
wait

# Summary per format: runs, inputs tried (of runs that finished), failed runs, peak RSS.
python3 - "$log" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
by = {}
for r in rows:
    by.setdefault(r["format"], []).append(r)
print("| format | properties | runs | inputs tried | failed runs | wall s | largest peak RSS |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for f, rs in by.items():
    ok = [r for r in rs if r["exit"] == "0"]
    bad = [r for r in rs if r["exit"] != "0"]
    wall = sum(float(r["seconds"]) for r in rs if r["seconds"] != "?")
    kb = max((int(r["peak_kb"]) for r in rs if r["peak_kb"] != "?"), default=0)
    props = len({r["property"] for r in rs})
    print(f"| {f} | {props} | {len(rs)} | {sum(int(r['cases']) for r in ok)} | {len(bad)} | {wall:.0f} | {kb/1024:.0f} MB |")
EOF
