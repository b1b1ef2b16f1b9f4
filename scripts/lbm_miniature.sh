#!/usr/bin/env bash
# The LBM paper's central experiment in miniature, on two CPU cores (docs/miniature.md):
#   1. pretrain one DiT policy on many sim tasks ("LBM"); the target tasks, and the composite tasks
#      that contain a target as a sub-task, are held out;
#   2. for each target and each data fraction f in FRACTIONS (percent of TARGET_DEMOS), finetune the
#      LBM on the first f% of the target's demonstrations, and train a single-task policy from
#      scratch on the same demonstrations for the same number of steps;
#   3. evaluate every policy of a target in one paired campaign (same trial seeds, so the same
#      initial conditions, for every policy), TRIALS trials per condition;
#   4. evaluate the LBM on its own pretraining tasks (LBM_TRIALS each: what pretraining gave);
#   5. judge with `lbmstats compare --by domain,condition,data_fraction` (finetuned vs single-task at
#      each fraction) and `lbmstats compare` over all policies of a target (across fractions), and
#      `lbmstats report`; draw success and task completion against data fraction.
#
# Usage: scripts/lbm_miniature.sh [OUT_DIR]          (default lbm-miniature/)
# Sizes come from the environment; the defaults are the run reported in docs/miniature.md.
# Resumable: every step writes its output atomically and is skipped when the output exists, and
# every training keeps a resumable state (CKPT.train-state), so an interrupted run continues where
# it stopped, to the same result (delete OUT_DIR to start over). Trainings run JOBS at a time, one
# torch thread each (busy-waiting threads make more than one per process slower on a shared machine).
set -euo pipefail

OUT=${1:-lbm-miniature}
TARGETS=${TARGETS:-mug_on_coaster,carrot_in_blue_bin}
# every task except the targets and the composites containing them (set_breakfast, sort_produce)
PRETRAIN_TASKS=${PRETRAIN_TASKS:-apple_on_plate,mug_on_plate,lemon_in_red_bin,red_block_on_shelf,stack_red_on_blue,build_tower,handover_bar,tray_on_pad,ball_in_chest}
PRE_DEMOS=${PRE_DEMOS:-60}        # expert demonstrations per pretraining task
PRE_STEPS=${PRE_STEPS:-3000}      # pretraining optimizer steps
TARGET_DEMOS=${TARGET_DEMOS:-100} # demonstrations recorded per target (100 %)
FRACTIONS=${FRACTIONS:-10,25,50,100}  # percent of TARGET_DEMOS used for finetuning / single-task
FT_STEPS=${FT_STEPS:-500}         # finetuning steps = single-task steps (the same budget)
TRIALS=${TRIALS:-100}             # evaluation trials per policy and condition
LBM_TRIALS=${LBM_TRIALS:-20}      # nominal trials of the LBM on each pretraining task (0: none)
CONDITIONS=${CONDITIONS:-nominal,physical_shift}
SEED=${SEED:-0}                   # training seed
CAMPAIGN_SEED=${CAMPAIGN_SEED:-$SEED}  # evaluation campaign seed (trial seeds); a confirmatory
                                  # campaign of the same checkpoints uses another one
THREADS=${THREADS:-1}             # torch threads per training process
JOBS=${JOBS:-2}                   # trainings / evaluation workers at a time
BATCH=${BATCH:-32}
TRAIN_ARGS=${TRAIN_ARGS:-}        # extra `lbmstats-policy train` options (every training)
FT_ARGS=${FT_ARGS:-}              # extra options of the finetunes only (e.g. their own --lr)
NORMALIZER=${NORMALIZER:-station} # one normaliser over all tasks; the finetunes inherit it
ONLY=${ONLY:-}                    # "single": only record the target demos and train the single-task
                                  # policies (they need no LBM; start them while pretraining data records)

here=$(cd "$(dirname "$0")/.." && pwd)
if ! command -v lbmstats-policy >/dev/null && [ -x "$here/.venv/bin/lbmstats-policy" ]; then
    PATH="$here/.venv/bin:$PATH"
fi
export OMP_NUM_THREADS=$THREADS MKL_NUM_THREADS=$THREADS OPENBLAS_NUM_THREADS=$THREADS
mkdir -p "$OUT"

step() { echo "== $*" >&2; }
have() { if [ -e "$1" ]; then echo "   reusing $1" >&2; return 0; fi; return 1; }
train() {  # train OUT_CKPT ARGS...: skip when the checkpoint exists; a rerun resumes its state file
    local ck=$1; shift
    have "$ck" && return 0
    # ARGS come after TRAIN_ARGS, so a finetune's FT_ARGS (in ARGS) win over TRAIN_ARGS (the last value counts)
    # shellcheck disable=SC2086  # TRAIN_ARGS is a list of options
    lbmstats-policy train --seed "$SEED" --threads "$THREADS" --batch-size "$BATCH" $TRAIN_ARGS "$@" \
        -o "$ck" > "$ck.log" 2>&1 || { echo "training $ck failed; see $ck.log" >&2; tail -3 "$ck.log" >&2; return 1; }
    tail -2 "$ck.log" | head -1 >&2
}

# 1. demonstrations (scripted expert). Pretraining and target demos use trial seeds far from the
#    evaluation campaign's (which derives its seeds from CAMPAIGN_SEED), so no evaluated initial condition
#    was demonstrated.
pre_data=()
for task in ${PRETRAIN_TASKS//,/ }; do
    f="$OUT/demos_$task.parquet"
    pre_data+=(--data "$f")
    [ "$ONLY" = single ] && continue
    step "demonstrations: $task ($PRE_DEMOS)"
    have "$f" || lbmstats-sim demos --task "$task" --n "$PRE_DEMOS" --seed 100000 -o "$f"
done
for target in ${TARGETS//,/ }; do
    f="$OUT/demos_${target}_$TARGET_DEMOS.parquet"
    step "demonstrations: $target ($TARGET_DEMOS)"
    have "$f" || lbmstats-sim demos --task "$target" --n "$TARGET_DEMOS" --seed 200000 -o "$f"
done

episodes() { echo $(( ($1 * TARGET_DEMOS + 99) / 100 )); }  # demos of a fraction, rounded up

# 2. pretraining, and (it does not need the LBM) the single-task trainings, side by side
single_jobs() {  # single_jobs SLOTS: the single-task trainings, SLOTS at a time
    local pids=()
    for target in ${TARGETS//,/ }; do
        for pct in ${FRACTIONS//,/ }; do
            train "$OUT/$target/single_task_$pct.safetensors" --data "$OUT/demos_${target}_$TARGET_DEMOS.parquet" \
                --episodes "$(episodes "$pct")" --steps "$FT_STEPS" --normalizer "$NORMALIZER" &
            pids+=($!)
            if [ "${#pids[@]}" -ge "$1" ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
        done
    done
    for p in "${pids[@]}"; do wait "$p"; done
}
for target in ${TARGETS//,/ }; do mkdir -p "$OUT/$target"; done
if [ "$ONLY" = single ]; then single_jobs "$JOBS"; exit 0; fi
step "pretrain on $PRETRAIN_TASKS ($PRE_STEPS steps), and the single-task policies ($FT_STEPS steps each)"
lbm_busy=0; [ -e "$OUT/lbm.safetensors" ] || lbm_busy=1  # a pretraining in progress holds one of the JOBS
train "$OUT/lbm.safetensors" "${pre_data[@]}" --steps "$PRE_STEPS" --normalizer "$NORMALIZER" &
pre_pid=$!
if [ "$JOBS" -gt "$lbm_busy" ]; then single_jobs $((JOBS - lbm_busy)); fi
wait "$pre_pid"
if [ "$JOBS" -le "$lbm_busy" ]; then single_jobs "$JOBS"; fi

# 3. finetuning, JOBS at a time
step "finetune on each target and fraction ($FT_STEPS steps each)"
pids=()
for target in ${TARGETS//,/ }; do
    for pct in ${FRACTIONS//,/ }; do
        # shellcheck disable=SC2086  # FT_ARGS is a list of options
        train "$OUT/$target/finetuned_$pct.safetensors" --data "$OUT/demos_${target}_$TARGET_DEMOS.parquet" \
            --episodes "$(episodes "$pct")" --steps "$FT_STEPS" --init "$OUT/lbm.safetensors" $FT_ARGS &
        pids+=($!)
        if [ "${#pids[@]}" -ge "$JOBS" ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
    done
done
for p in "${pids[@]}"; do wait "$p"; done

# 4. what pretraining gave: the LBM on each of its own pretraining tasks (reported, not judged)
if [ "$LBM_TRIALS" -gt 0 ]; then
    step "evaluate the LBM on its pretraining tasks ($LBM_TRIALS nominal trials each)"
    t="$OUT/lbm_pretraining_tasks.parquet"
    have "$t" || lbmstats-policy eval "$OUT/lbm.safetensors" --label lbm --tasks "$PRETRAIN_TASKS" \
        --conditions nominal --trials "$LBM_TRIALS" --seed "$CAMPAIGN_SEED" --workers "$JOBS" -o "$t"
fi

# 5. one paired campaign per target: every policy of the target on the same trials
tables=()
for target in ${TARGETS//,/ }; do
    ckpts=(); labels=()
    for kind in finetuned single_task; do
        for pct in ${FRACTIONS//,/ }; do
            ckpts+=("$OUT/$target/${kind}_$pct.safetensors"); labels+=("${kind}_$pct")
        done
    done
    step "evaluate $target (${#ckpts[@]} policies x $TRIALS trials x $CONDITIONS)"
    t="$OUT/$target/rollouts.parquet"
    have "$t" || lbmstats-policy eval "${ckpts[@]}" --label "$(IFS=,; echo "${labels[*]}")" --tasks "$target" \
        --conditions "$CONDITIONS" --trials "$TRIALS" --seed "$CAMPAIGN_SEED" --workers "$JOBS" -o "$t"
    tables+=("$t")
done

# 6. statistics: one table of every target's campaign (pairs never cross tasks)
step "compare and report"
python - "$OUT/rollouts.parquet" "${tables[@]}" <<'EOF'
import sys

import pandas as pd

from lbmstats.schema import read_rollouts, write_rollouts

write_rollouts(pd.concat([read_rollouts(p) for p in sys.argv[2:]], ignore_index=True), sys.argv[1])
EOF
lbmstats compare "$OUT/rollouts.parquet" --by domain,condition,data_fraction --format json -o "$OUT/compare_by_fraction.json"
lbmstats compare "$OUT/rollouts.parquet" --by domain,condition,data_fraction -o "$OUT/compare_by_fraction.txt"
lbmstats compare "$OUT/rollouts.parquet" --by domain,condition --format json -o "$OUT/compare_all.json"
lbmstats compare "$OUT/rollouts.parquet" --by domain,condition -o "$OUT/compare_all.txt"
lbmstats report "$OUT/rollouts.parquet" --by domain,condition,data_fraction -o "$OUT/report.html"
python "$here/scripts/miniature_figures.py" "$OUT"
echo "results: $OUT/compare_by_fraction.txt, $OUT/compare_all.txt, $OUT/report.html, $OUT/figures/" >&2
