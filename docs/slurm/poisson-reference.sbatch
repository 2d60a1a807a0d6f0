#!/bin/bash
# One part of a sharded Walk-on-Spheres reference per task of a Slurm job array.
#
# Task K of an array 0..N-1 computes part K/N (the pixels p with p mod N = K) and writes
# $PARTS_DIR/part-K-of-N.safetensors. Submit the array and the merge that waits for it with
# submit-poisson-reference.sh, or by hand:
#
#   jid=$(sbatch --parsable --array=0-$((N-1)) docs/slurm/poisson-reference.sbatch)
#   sbatch --dependency=afterok:${jid%%;*} --wrap "gilo reference merge parts/part-*-of-$N.safetensors -o REF.safetensors"
#
# N is $N if set (to rerun some tasks: N=8 sbatch --array=3,5 ...), else the size of the array,
# SLURM_ARRAY_TASK_COUNT, which must then be exactly 0-(N-1) (a throttle such as %4 is fine). The run is set by the environment, which sbatch passes on:
# DOMAIN (a built-in name or a domain JSON on a shared path), RES, Z_BINS (unset: the domain's
# default bins, gilo_poisson::reference::default_z_bins), WALKS, SEED,
# FOOTPRINT, PARTS_DIR and GILO (the binary). Every part must use the same values; the merge
# refuses parts that disagree.
#SBATCH --job-name=gilo-reference
#SBATCH --cpus-per-task=16
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --output=gilo-reference-%A_%a.log
set -euo pipefail

: "${GILO:=gilo}" "${DOMAIN:=disk}" "${RES:=96}" "${WALKS:=12000}" "${SEED:=1}"
: "${FOOTPRINT:=pixel}" "${PARTS_DIR:=parts}"
K=${SLURM_ARRAY_TASK_ID:?run this as a job array: sbatch --array=0-N-1}
N=${N:-${SLURM_ARRAY_TASK_COUNT:?run this as a job array: sbatch --array=0-N-1}}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

mkdir -p "$PARTS_DIR"
"$GILO" poisson reference --domain "$DOMAIN" --res "$RES" ${Z_BINS:+--z-bins "$Z_BINS"} --walks "$WALKS" \
    --seed "$SEED" --footprint "$FOOTPRINT" --shard "$K/$N" -o "$PARTS_DIR/part-$K-of-$N.safetensors"
