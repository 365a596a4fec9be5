#!/usr/bin/env bash
# A seatwin study SIGKILLed three times mid-compile and resumed: memory in use, compilers at
# once, and the rows kept.
#
# Run (with the project's environment active, `seatwin` on the PATH):
#     bash benchmarks/kill_resume_memory.sh [SECONDS_BETWEEN_KILLS]   (default 45)
#
# An empty compile cache (a temporary SEATWIN_CACHE), so that the cycle Jacobian's compile (a
# 14.8 MB C source, about 4 min and 5.6 GB at -O1) runs through the kills. The study: the
# reference engine at 4 loads x 10 ambient temperatures (40 points), default workers. Printed:
# the peak memory in use on the machine and in compilers, the most compilers at once, the
# compilers of one library at once (from the lock file each compiler holds open: at most one),
# and the result's rows, unique points and statuses. The sampler runs until the last compiler has finished.
set -euo pipefail
gap=${1:-45}
work=$(mktemp -d)
export SEATWIN_CACHE="$work/cache"
cd "$work"
printf "point,amb.T\n" > design.csv
for i in $(seq 0 9); do echo "$i,$((290 + 2 * i))" >> design.csv; done
study() { seatwin study w8l50df --design design.csv --load 100 75 50 25 --out out.parquet --no-progress; }
sample() {
  set +e +o pipefail  # ps and pgrep fail when no compiler runs: keep sampling
  while true; do
    used=$(free -m | awk '/Mem:/{print $3}')
    n=$(pgrep -c cc1 || true)
    cc=$(ps -C cc1 -o rss= | awk '{s+=$1} END {print int(s/1024)}')
    # compilers per library: each compiler holds its library's lock file open (inherited from
    # the detached shell); the most compilers holding one lock
    dup=$(for p in $(pgrep cc1 || true); do ls -l "/proc/$p/fd" 2>/dev/null | grep -o '[^/]*\.lock$'; done | sort | uniq -c | awk 'BEGIN{m=0} {if ($1>m) m=$1} END {print m}')
    echo "$used $n $cc $dup" >> mem.log
    sleep 2
  done
}
sample & sampler=$!
for k in 1 2 3; do
  setsid bash -c "$(declare -f study); study" > "run$k.log" 2>&1 &
  pid=$!
  disown "$pid"  # no job-control message when it is killed
  sleep "$gap"
  kill -9 -- "-$pid" 2>/dev/null || true
  echo "run $k killed after $gap s"
  sleep 3
done
t0=$(date +%s)
status=0
study > final.log 2>&1 || status=$?
echo "resumed run: exit $status after $(( $(date +%s) - t0 )) s: $(tail -1 final.log)"
while pgrep cc1 > /dev/null; do sleep 5; done
kill "$sampler"
awk '{if ($1>m) m=$1; if ($2>n) n=$2; if ($3>c) c=$3; if ($4>d) d=$4} END {printf "peak memory in use %d MB, in compilers %d MB; at most %d compilers at once, %d of one library\n", m, c, n, d}' mem.log
python - <<'PY'
import pandas as pd
d = pd.read_parquet("out.parquet")
print(f"result: {len(d)} rows, {d['point'].nunique()} unique points, {d['status'].value_counts().to_dict()}")
PY
echo "files in $work"
