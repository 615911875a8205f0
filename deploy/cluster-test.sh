#!/usr/bin/env bash
# The cluster test: builds the images, starts the compose cluster with 3 workers,
# submits a small job over HTTP, SIGKILLs one worker container mid-render and then
# the coordinator container (restarting it on its volume), waits for the job,
# downloads the outputs and checks the volume equals a local render of the same job.
# Containers, networks and volumes are removed on every exit, failed or not.
#
#   deploy/cluster-test.sh          (needs docker, docker compose or docker-compose,
#                                    python3 with numpy + openexr)
set -euo pipefail
cd "$(dirname "$0")/.."

started=$(date +%s)
log() { printf '[cluster-test %3ss] %s\n' "$(($(date +%s) - started))" "$*" >&2; }
fail() { log "FAIL: $*"; exit 1; }

if ! docker info > /dev/null 2>&1; then
  log "the Docker daemon is not answering; starting it"
  service docker start > /dev/null 2>&1 || (nohup dockerd > /tmp/lux-dockerd.log 2>&1 &)
  for _ in $(seq 1 30); do docker info > /dev/null 2>&1 && break; sleep 1; done
  docker info > /dev/null 2>&1 || fail "no Docker daemon"
fi
if docker compose version > /dev/null 2>&1; then
  compose_cmd=(docker compose)
elif command -v docker-compose > /dev/null; then
  compose_cmd=(docker-compose)
else
  fail "neither 'docker compose' nor docker-compose is installed"
fi

project="luxct$$"
work=$(mktemp -d)
export LUX_TAG=cluster-test
export LUX_TOKEN_SECRET="$work/token"
export LUX_BIND=127.0.0.1
LUX_PORT=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export LUX_PORT
# Short leases, so the killed worker's unit is handed out again within seconds.
export LUX_LEASE_TTL_S=3
compose() { "${compose_cmd[@]}" --project-name "$project" --file deploy/docker-compose.yml "$@"; }

cleanup() {
  local rc=$?
  trap - EXIT
  if [ "$rc" != 0 ]; then
    log "failed with status $rc; the cluster's last log lines:"
    compose logs --no-color --tail=30 2>&1 || true
  fi
  compose down --volumes --remove-orphans --timeout 10 > /dev/null 2>&1 || true
  local left
  left=$(
    docker ps -aq --filter "label=com.docker.compose.project=$project"
    docker network ls -q --filter "label=com.docker.compose.project=$project"
    docker volume ls -q --filter "label=com.docker.compose.project=$project"
  )
  if [ -n "$left" ]; then
    log "cleanup left these behind: $left"
    [ "$rc" != 0 ] || rc=1
  else
    log "cleaned up: no containers, networks or volumes of project $project remain"
  fi
  rm -rf "$work"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

log "building the images (static binaries, FROM scratch)"
deploy/build-images.sh "$LUX_TAG"
lux=target/x86_64-unknown-linux-gnu/release/lux

head -c 32 /dev/urandom | base64 | tr -d '/+=\n' > "$work/token"
chmod 0444 "$work/token"
url="http://127.0.0.1:$LUX_PORT"
client=(--coordinator "$url" --token-file "$work/token")
# Big enough that the kills land mid-render on a 2-core machine (about a minute), small enough for CI.
job_flags=(--width 128 --height 96 --spp 1024 --bins 100 --tile 32 --batch-spp 32 --seed 7)

compose config --quiet
log "starting the cluster: coordinator + 3 workers, API on $url"
compose up --detach --scale worker=3
running=$(compose ps -q worker | wc -l)
[ "$running" = 3 ] || fail "expected 3 worker containers, found $running"
for c in $(compose ps -q); do
  user=$(docker inspect --format '{{.Config.User}}' "$c")
  [ "$user" = 10001:10001 ] || fail "container ${c:0:12} runs as '$user', not 10001:10001"
done

for _ in $(seq 1 60); do
  "$lux" health "${client[@]}" 2> /dev/null && break
  sleep 1
done
"$lux" health "${client[@]}" || fail "the coordinator never answered /healthz"
if curl -fsS -o /dev/null "$url/v1/jobs" 2> /dev/null; then fail "the API answered without the token"; fi
log "coordinator healthy; /v1/jobs refuses a request without the token"

progress() { # prints "units_done units_total phase"
  "$lux" status "$1" "${client[@]}" |
    python3 -c 'import json, sys; s = json.load(sys.stdin); print(s["units_done"], s["units_total"], s["phase"])'
}
wait_for_units() { # job, at least this many units done, timeout seconds
  local deadline=$(($(date +%s) + $3)) done total phase
  while :; do
    read -r done total phase < <(progress "$1")
    [ "$phase" != done ] || fail "the job finished ($done/$total) before the faults were injected; make it bigger"
    [ "$done" -lt "$2" ] || { echo "$done $total"; return; }
    [ "$(date +%s)" -lt "$deadline" ] || fail "no progress: $done/$total units after $3 s"
    sleep 0.2
  done
}

job=$("$lux" submit "${job_flags[@]}" "${client[@]}")
log "submitted job $job (${job_flags[*]})"
read -r _ total _ < <(progress "$job")

read -r done _ < <(wait_for_units "$job" $((total / 5)) 120)
# No `| head` here: with pipefail, head closing the pipe early kills the writer with SIGPIPE (status 141).
workers=$(compose ps -q worker)
victim=${workers%%$'\n'*}
docker kill --signal KILL "$victim" > /dev/null
log "SIGKILLed worker container ${victim:0:12} mid-render at $done/$total units"

read -r done _ < <(wait_for_units "$job" $((total / 2)) 120)
coordinator=$(compose ps -q coordinator)
docker kill --signal KILL "$coordinator" > /dev/null
log "SIGKILLed the coordinator container ${coordinator:0:12} at $done/$total units"
docker start "$coordinator" > /dev/null
for _ in $(seq 1 60); do
  "$lux" health "${client[@]}" 2> /dev/null && break
  sleep 0.5
done
read -r after _ phase < <(progress "$job")
log "restarted the coordinator on its volume: job $job reloaded at $after/$total units ($phase)"
[ "$after" -ge "$done" ] || fail "the restarted coordinator lost merged units: $after < $done"

"$lux" wait "$job" --timeout-s 600 "${client[@]}" 2> /dev/null || fail "job $job did not finish"
log "job $job done; downloading its outputs"
"$lux" fetch "$job" --out "$work/cluster" "${client[@]}"
# The images carry no ffmpeg: the coordinator encodes the movie in process.
[ -s "$work/cluster/video.mp4" ] || fail "the cluster job has no video.mp4"
if command -v ffprobe > /dev/null; then
  frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 \
    "$work/cluster/video.mp4")
  [ "$frames" = 100 ] || fail "the cluster job's video.mp4 has $frames frames, expected 100"
  log "the cluster job's video.mp4: $frames H.264 frames"
fi
log "worker containers now: $(docker ps -a --filter "label=com.docker.compose.project=$project" \
  --filter "label=com.docker.compose.service=worker" --format '{{.Names}}={{.State}}' | sort | tr '\n' ' ')"

log "rendering the same job locally"
"$lux" render "${job_flags[@]}" --out "$work/local" --no-video --quiet
log "comparing the cluster's volume with the local render"
python3 deploy/compare-volumes.py "$work/cluster" "$work/local"
log "PASS: job $job survived a worker SIGKILL and a coordinator restart; volume equals the local render"
