#!/usr/bin/env bash
# Ingest, then occlusion, of a survey as Slurm array jobs on a shared file system.
#
#   examples/slurm_ingest.sh /shared/survey.sgy /shared/survey.zarr
#
# Each stage: its plan is made once, an array job runs one task per element, and a dependent
# job finalizes. A failed or killed element is rerun with the same index (it rewrites the same
# bytes); `seisocc task status STORE` lists what is missing. THREADS and MEMORY set each
# task's --threads and --memory.
set -euo pipefail
threads="${THREADS:-4}" memory="${MEMORY:-4GiB}"
export THREADS="$threads" MEMORY="$memory"

# Submits the array of the plan in STORE and its finalize; prints the finalize job's id.
submit_tasks() {
    local store="$1" tasks="$2" array
    array=$(sbatch --parsable --array=0-$((tasks - 1)) --cpus-per-task="$threads" \
        --wrap "seisocc task run '$store' --task \$SLURM_ARRAY_TASK_ID --threads $threads --memory $memory")
    sbatch --parsable --dependency=afterok:"$array" --wrap "seisocc task finalize '$store'"
}

tasks_of() {
    python3 -c 'import json, sys; print(json.load(sys.stdin)["tasks"])'
}

if [ "${1:-}" = "--occlusion" ]; then
    # Run as a job once the ingest is finalized: the occlusion's plan, array and finalize.
    store="$2"
    tasks=$(seisocc plan occlusion "$store" --radius 8 --task-columns 4 --json | tasks_of)
    submit_tasks "$store" "$tasks"
    exit 0
fi

survey="$1" store="$2"
tasks=$(seisocc plan ingest "$survey" -o "$store" --task-columns 8 --json | tasks_of)
finalized=$(submit_tasks "$store" "$tasks")
sbatch --dependency=afterok:"$finalized" "$0" --occlusion "$store"
