#!/usr/bin/env bash
# does Eq. 22 pay? the ctde set with Eq. 22 off (loss.comm.coeff=0): pi_c trained by the
# positive-signalling loss alone; seeds 0 and 1 against PP20 (the preset) seeds 0 and 1.
#   uavcomm-train <ctde set> loss.comm.coeff=0 threads=1 seed=S
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
"$here/studies/common/stream.sh" e800 \
  "PQ0_aux20only_pos_cp_lra3_s0|$ctde loss.comm.coeff=0 seed=0" \
  "PQ0_aux20only_pos_cp_lra3_s1|$ctde loss.comm.coeff=0 seed=1"
