# Sourced by setup.sh. Another apt or dpkg process (unattended upgrades, a second set-up) can
# hold apt's lock for minutes: wait for it instead of failing. dpkg's lock has a timeout option
# (-o DPkg::Lock::Timeout); apt-get update's lists lock has none, so commands are retried.
APT_WAIT_S=${APT_WAIT_S:-600}        # give up after this many seconds of retrying
APT_RETRY_SLEEP=${APT_RETRY_SLEEP:-10}

apt_retry() {
  local waited=0
  until "$@"; do
    if [ "$waited" -ge "$APT_WAIT_S" ]; then
      echo "apt: still failing after ${waited} s: $*" >&2
      return 1
    fi
    echo "apt is busy or failed (another apt/dpkg process may hold its lock); retrying in ${APT_RETRY_SLEEP} s" >&2
    sleep "$APT_RETRY_SLEEP"
    waited=$((waited + APT_RETRY_SLEEP))
  done
}
