#!/bin/sh
# vcan-guest-init.sh VM_DIR -- runs INSIDE the QEMU guest started by scripts/vcan-vm.
#
# Brings up SocketCAN vcan0, runs VM_DIR/cmd.sh with bash in the current directory (the repo
# root, shared read-write with the host) and records progress in VM_DIR/status so the host can
# tell a command failure from a guest crash or a timeout:
#   booted <uptime_s>        guest userspace reached this script
#   running <uptime_s>       vcan0 is up, the command has started
#   exit <status>            the command finished with <status>
#   setup-failed             vcan0 could not be brought up (this script exits 125)
# The guest's /tmp is not the host's: anything the host must see goes under VM_DIR or the repo.
vm_dir=${1:?usage: vcan-guest-init.sh VM_DIR}

put_status() {
	# Write-then-rename so the host never reads a half-written line.
	printf '%s\n' "$1" >"$vm_dir/status.tmp" && mv -f "$vm_dir/status.tmp" "$vm_dir/status"
}

uptime_s() {
	cut -d' ' -f1 /proc/uptime
}

put_status "booted $(uptime_s)"

# Host-provided environment: PATH with the host's real python first, caches in the guest's /tmp,
# VCAN_VM_CACHED_MOUNTS.
. "$vm_dir/env.sh"

# Re-mount the interpreter prefix from its own read-only 9p export with cache=loose, so the page
# cache survives between processes (the root 9p mount is cache=none). Best effort: on failure the
# same files are still reachable, just slower, through the root mount.
for pair in $VCAN_VM_CACHED_MOUNTS; do
	mount -t 9p -o ro,trans=virtio,version=9p2000.L,cache=loose,msize=524288,access=any \
		"${pair%%=*}" "${pair#*=}" ||
		echo "vcan-vm (guest): could not mount ${pair#*=} with caching; continuing uncached" >&2
done

if ! setup_err=$( { modprobe -a vcan can_raw can_bcm &&
	ip link add dev vcan0 type vcan &&
	ip link set up vcan0; } 2>&1); then
	put_status setup-failed
	echo "vcan-vm (guest): could not bring up vcan0: $(printf '%s' "$setup_err" | tr '\n' ' ')" >&2
	exit 125
fi

put_status "running $(uptime_s)"
bash "$vm_dir/cmd.sh"
rc=$?
put_status "exit $rc"
exit "$rc"
