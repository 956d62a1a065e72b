#!/usr/bin/env bash
# Retakes ui/docs/gui.png: the GUI in a virtual X display during a demo session.
# Needs (Debian): apt-get install xvfb imagemagick libgl1-mesa-dri
# WAIT=seconds into the demo (default 40: about 80 trials at the demo's pace).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p pourlab-ui
root=$PWD
tmp=$(mktemp -d)
xvfb-run -a -s "-screen 0 1600x1000x24" sh -c \
  "cd $tmp && $root/target/release/pourlab gui --demo & sleep ${WAIT:-40}; import -window root $root/ui/docs/gui.png; kill \$!"
echo "wrote ui/docs/gui.png"
