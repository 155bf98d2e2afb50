# Sourced by the set-up scripts: a line on stderr every 20 s while a long,
# quiet step runs (a build under maturin or pip prints nothing for minutes,
# and a log has no progress bar), so that no step is silent for longer.
#   start_ticker "setup_python: still building the wheel"   # prints "... (40 s)"
#   long_command
#   stop_ticker
# A script whose caller already ticks (POSEBENCH_TICKING=1, which
# start_ticker exports to what runs meanwhile) adds no ticker of its own.
start_ticker() {
    local label=$1
    [ "${POSEBENCH_TICKING:-}" = 1 ] && return 0
    export POSEBENCH_TICKING=1
    (
        started=$SECONDS
        while sleep 20 >/dev/null 2>&1; do
            echo "$label ($((SECONDS - started)) s)" >&2
        done
    ) &
    ticker_pid=$!
}

stop_ticker() {
    if [ -n "${ticker_pid:-}" ]; then
        kill "$ticker_pid" 2>/dev/null || true
        wait "$ticker_pid" 2>/dev/null || true
        ticker_pid=""
        unset POSEBENCH_TICKING
    fi
}
