#!/bin/bash
# One sitting: each learner on driving/ring with the AVX2 kernel (EFTB_GEMM_AVX2=1) and with AVX-512.
# results/speed/ring_2026-12-25b/sit.sh  (EFTB=path/to/eftb OUT=/tmp/ring512); times_sitting*.txt are its output
B=${EFTB:-target/release/eftb}
O=${OUT:-/tmp/ring512}; mkdir -p $O
cd "$(dirname "$0")/../../.."
for spec in "maddpg 9000" "mappo 9000" "qmix 120000" "td3 45000"; do
  set -- $spec
  for v in avx2 avx512; do
    if [ $v = avx2 ]; then export EFTB_GEMM_AVX2=1; else unset EFTB_GEMM_AVX2; fi
    s=$(date +%s.%N)
    /usr/bin/time -f "%e s wall %U s user" -o $O/$1_$v.time $B train --algo $1 --env driving/ring --frames $2 --seed 0 --out $O/$1_$v > $O/$1_$v.log 2>&1
    echo "$1 $2 $v $(cat $O/$1_$v.time) uptime: $(uptime | sed 's/.*load/load/')"
  done
  cmp $O/$1_avx2/train.csv $O/$1_avx512/train.csv && echo "$1 train.csv identical"
done
for v in avx2 avx512; do
  if [ $v = avx2 ]; then export EFTB_GEMM_AVX2=1; else unset EFTB_GEMM_AVX2; fi
  /usr/bin/time -f "%e s wall %U s user %M KB" -o $O/mappo96k_$v.time $B train --algo mappo --env driving/ring --frames 96000 --seed 0 --out $O/mappo96k_$v > $O/mappo96k_$v.log 2>&1
  echo "mappo 96000 $v $(cat $O/mappo96k_$v.time) uptime: $(uptime | sed 's/.*load/load/')"
done
cmp $O/mappo96k_avx2/train.csv $O/mappo96k_avx512/train.csv && echo "mappo96k train.csv identical"
