# The checks of the root lanes' scripts (tests/access/run.sh, deploy/test-deb.sh), sourced by them:
# `check NAME COMMAND...` prints one PASS or FAIL line per check (a failure also shows the end of
# what the command printed), and `checks_done` the last line, `N passed, M failed`, failing if any
# check did.
passed=0 failed=0
check() {
  local output
  if output=$("${@:2}" 2>&1); then
    echo "PASS  $1"; passed=$((passed + 1))
  else
    echo "FAIL  $1"; failed=$((failed + 1))
    [ -z "$output" ] || tail -n 5 <<<"$output" | sed 's/^/      /'
  fi
}
checks_done() {
  echo "$passed passed, $failed failed"
  [ "$failed" = 0 ]
}
