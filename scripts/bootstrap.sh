#!/usr/bin/env bash
# Create .venv with the pinned dependencies and install the eight packages into it.
# Idempotent: skips everything when requirements and sources are unchanged since the last run.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.quad-install-stamp"
python="${PYTHON:-python3}"

fingerprint() {
  # requirements + every tracked-or-new file of src/ and config/ (not build artefacts)
  (cd "$root" && find requirements.txt requirements.lock src config -type f \
      ! -path '*/__pycache__/*' ! -path '*.egg-info/*' ! -path '*/build/*' ! -name '*.pyc' \
      -print0 2>/dev/null | sort -z | xargs -0 sha256sum) | sha256sum | cut -d' ' -f1
}

want="$(fingerprint)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

if ! "$python" -c 'import sys; sys.exit(not ((3, 10) <= sys.version_info[:2] <= (3, 13)))'; then
  echo "bootstrap: $python is $("$python" --version 2>&1); ROS 2 Jazzy wheels need Python 3.10-3.13" >&2
  exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "bootstrap: creating $venv"
  "$python" -m venv "$venv"
fi
# Never inherit another venv's ROS bootstrap state (docs/references.md, "ROS 2").
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE PYTHONPATH
pip=("$venv/bin/python" -m pip --disable-pip-version-check --quiet)
echo "bootstrap: installing pinned dependencies"
"${pip[@]}" install -c "$root/requirements.lock" -r "$root/requirements.txt"
echo "bootstrap: installing packages from src/"
# Not editable: pip's editable installs drop data_files (ament markers, share/, config/).
"${pip[@]}" install --no-deps --no-build-isolation --force-reinstall \
  "$root"/src/quad_common "$root"/src/quad_sim "$root"/src/quad_estimation \
  "$root"/src/quad_control "$root"/src/quad_planning "$root"/src/quad_bag \
  "$root"/src/quad_evaluation "$root"/src/quad_bringup
rm -rf "$root"/src/*/build "$root"/src/*/*.egg-info
echo "$want" > "$stamp"
echo "bootstrap: done"
