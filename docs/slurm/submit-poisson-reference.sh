#!/bin/bash
# Submits a sharded WoS reference to Slurm: a job array of N parts (poisson-reference.sbatch),
# then a merge job that starts once every part has succeeded (afterok) and writes OUT.
#
#   N=32 DOMAIN=star RES=64 WALKS=16000 docs/slurm/submit-poisson-reference.sh star.ref.safetensors
#
# The other variables are those of poisson-reference.sbatch. If a part fails, the merge never
# starts (its dependency can no longer be met): rerun the failed tasks with the same settings and
# N, e.g. `N=8 sbatch --array=3,5 docs/slurm/poisson-reference.sbatch`, then run the merge line
# below by hand.
set -euo pipefail

OUT=${1:?usage: N=.. [DOMAIN=.. RES=.. ...] submit-poisson-reference.sh OUT.safetensors}
: "${N:=8}" "${PARTS_DIR:=parts}" "${GILO:=gilo}"
export N PARTS_DIR GILO

array=$(sbatch --parsable --array=0-$((N - 1)) "$(dirname "$0")/poisson-reference.sbatch")
merge=$(sbatch --parsable --dependency=afterok:"${array%%;*}" --job-name=gilo-reference-merge \
    --output=gilo-reference-merge-%j.log \
    --wrap "$GILO reference merge $PARTS_DIR/part-*-of-$N.safetensors -o $OUT")
echo "parts: job ${array%%;*} (array 0-$((N - 1))), merge: job ${merge%%;*} -> $OUT"
