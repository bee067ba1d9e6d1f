#!/usr/bin/env bash
# Health check of the clearance service on the cart (docs/deployment.md). Exit 0 healthy,
# 1 unhealthy, with one line per check. Usable from monitoring: deploy/health-check.sh -q
set -u
quiet=0
[[ "${1:-}" == "-q" ]] && quiet=1
unit=clearance.service
state_dir=/var/lib/clearance
bad=0
say() { [[ $quiet == 1 ]] || echo "$@"; }
check() { # name, condition result (0 ok), detail
    if [[ $2 == 0 ]]; then say "ok    $1${3:+: $3}"; else say "FAIL  $1${3:+: $3}"; bad=1; fi
}

active=$(systemctl is-active "$unit" 2>/dev/null)
check "service active" "$([[ $active == active ]]; echo $?)" "$active"
restarts=$(systemctl show -p NRestarts --value "$unit" 2>/dev/null || echo "?")
check "no supervisor restarts" "$([[ $restarts == 0 ]]; echo $?)" "NRestarts=$restarts"
# Stage crashes, restarts, missed budgets and FAULTs in the last minute (the supervisor and the
# alert stage log every one of them).
recent=$(journalctl -u "$unit" --since "-60s" -q --no-pager 2>/dev/null \
    | grep -ciE 'fault|restart|budget|stale|error' || true)
check "no faults in the journal (60 s)" "$([[ ${recent:-0} == 0 ]]; echo $?)" "${recent:-0} lines"
events="$state_dir/alert-events.jsonl"
if [[ -f $events ]]; then
    last=$(tail -n 1 "$events")
    check "last alert transition" "$([[ $last != *FAULT* ]]; echo $?)" "$last"
else
    say "info  no alert event log yet ($events)"
fi
for tool in ping; do command -v $tool >/dev/null || continue
    for host in $(grep -E '^\s*host\s*=' /etc/clearance/cart.toml 2>/dev/null | sed -E 's/.*"(.*)".*/\1/'); do
        ping -c 1 -W 1 "$host" >/dev/null 2>&1
        check "reachable $host" $? ""
    done
done
exit $bad
