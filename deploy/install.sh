#!/usr/bin/env bash
# Installs Capstan as systemd services, idempotently: binaries, units,
# configuration, the capstan user and group, udev rules.
#
#   deploy/install.sh --profile sim|hardware [--bin-dir DIR] [--root DIR] [--now]
#
# --profile   sim: rig-sim stands in for the motor board and the IMU
#             modules; hardware: the board on /dev/capstan-board and the
#             modules on /dev/capstan-i2c (udev rules name them).
# --bin-dir   where the release binaries are (default: target/release of
#             this checkout; build with `cargo build --release --workspace --bins`).
# --root      install into this root file system instead of / (an image
#             being built); systemd there is not asked to reload.
# --now       start capstan.target once installed.
#
# Configuration already in /etc/capstan is kept; the shipped defaults land
# beside it as *.dist when they differ. Running it again changes nothing
# else; running it with the other profile switches profiles.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
profile=""
bin_dir="$here/../target/release"
root=""
start_now=0
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="${2:-}"; shift 2 ;;
    --bin-dir) bin_dir="${2:-}"; shift 2 ;;
    --root) root="${2:-}"; shift 2 ;;
    --now) start_now=1; shift ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$profile" in
  sim|hardware) ;;
  *) echo "install.sh: --profile: expected sim or hardware, got '${profile}'" >&2; exit 2 ;;
esac
[ "$(id -u)" -eq 0 ] || { echo "install.sh: must run as root" >&2; exit 1; }

services=(motor-io ads change-detector reference teleop controller logger gateway viz)
binaries=("${services[@]}" capstan)
[ "$profile" = sim ] && binaries+=(rig-sim)
for b in "${binaries[@]}"; do
  [ -x "$bin_dir/$b" ] || { echo "install.sh: $bin_dir/$b: missing; build with cargo build --release --workspace --bins" >&2; exit 1; }
done

# Commands on the installed system (in the root file system with --root).
in_root() { if [ -n "$root" ]; then chroot "$root" "$@"; else "$@"; fi; }

# What the binaries need at run time (capstan draws its plots through
# fontconfig and freetype), from the distribution when it has apt.
runtime=(libfontconfig1 libfreetype6 fonts-dejavu-core)
missing=()
for pkg in "${runtime[@]}"; do
  in_root dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  if in_root sh -c 'command -v apt-get' >/dev/null; then
    in_root apt-get update -qq
    DEBIAN_FRONTEND=noninteractive in_root apt-get install -y -qq "${missing[@]}"
  else
    echo "install.sh: install these first: ${missing[*]}" >&2; exit 1
  fi
fi

lib="$root/usr/lib/capstan"
units="$root/usr/lib/systemd/system"
etc="$root/etc/capstan"

# The user and group the services run as; i2c owns the I2C buses (udev).
in_root getent group i2c >/dev/null || in_root groupadd --system i2c
# input owns the master device (udev), for the hardware profile's teleop.
in_root getent group input >/dev/null || in_root groupadd --system input
in_root getent group capstan >/dev/null || in_root groupadd --system capstan
if ! in_root getent passwd capstan >/dev/null; then
  in_root useradd --system --gid capstan --no-create-home --home-dir /nonexistent \
    --shell /usr/sbin/nologin --comment "Capstan services" capstan
fi

install -d -m 0755 "$lib" "$units" "$root/usr/bin" "$root/usr/share/doc/capstan" \
  "$root/usr/lib/udev/rules.d"
for b in "${binaries[@]}"; do
  install -m 0755 "$bin_dir/$b" "$lib/$b"
done
ln -sf /usr/lib/capstan/capstan "$root/usr/bin/capstan"

install -d -m 0755 "$etc"
# The gateway's certificates (ca.pem, sbc.pem, sbc.key from `capstan
# certs`, docs/network.md): the services' user's alone.
install -d -m 0700 "$etc/certs"
in_root chown capstan:capstan /etc/capstan/certs
for f in "$here"/etc/capstan/*; do
  name="$(basename "$f")"
  if [ ! -e "$etc/$name" ]; then
    install -m 0644 "$f" "$etc/$name"
  elif ! cmp -s "$f" "$etc/$name"; then
    install -m 0644 "$f" "$etc/$name.dist"
  fi
done

install -m 0644 "$here"/systemd/capstan.target "$here"/systemd/capstan-*.service "$units/"
# Drop-ins: what every unit shares (capstan-.service.d), the real-time
# settings of motor-io and the controller, the gateway's and the live
# view's network policies.
for d in "$here"/systemd/capstan-*.service.d; do
  install -d -m 0755 "$units/$(basename "$d")"
  install -m 0644 "$d"/*.conf "$units/$(basename "$d")/"
done
# The profile: its units and drop-ins in, the other profile's out.
other=hardware; [ "$profile" = hardware ] && other=sim
for d in "$here/systemd/$other"/*.service.d; do
  rm -f "$units/$(basename "$d")/profile.conf"
done
for u in "$here/systemd/$other"/*.service; do
  [ -e "$u" ] && rm -f "$units/$(basename "$u")"
done
for d in "$here/systemd/$profile"/*.service.d; do
  install -d -m 0755 "$units/$(basename "$d")"
  install -m 0644 "$d/profile.conf" "$units/$(basename "$d")/profile.conf"
done
for u in "$here/systemd/$profile"/*.service; do
  [ -e "$u" ] && install -m 0644 "$u" "$units/"
done
echo "$profile" > "$etc/profile"

# The operator trace the sim profile's simulated master plays, and the
# shipped device mappings.
install -d -m 0755 "$root/usr/share/capstan/teleop"
install -m 0644 "$here"/../data/teleop/* "$root/usr/share/capstan/teleop/"

install -m 0644 "$here/udev/60-capstan.rules" "$root/usr/lib/udev/rules.d/"
install -m 0644 "$here/../README.md" "$root/usr/share/doc/capstan/README.md"

if [ -z "$root" ] && [ -d /run/systemd/system ]; then
  systemctl daemon-reload
  udevadm control --reload 2>/dev/null || true
  systemctl enable capstan.target
  [ "$start_now" -eq 1 ] && systemctl restart capstan.target
else
  in_root systemctl enable capstan.target
  [ "$start_now" -eq 1 ] && echo "install.sh: --now ignored: systemd is not running here" >&2
fi
echo "Capstan installed ($profile profile): systemctl start capstan.target"
