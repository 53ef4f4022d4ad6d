#!/usr/bin/env bash
# Removes what install.sh installed: stops and disables capstan.target,
# removes the units, binaries, udev rules and docs. Keeps /etc/capstan, the
# MCAP logs in /var/log/capstan and the capstan user unless --purge.
#
#   deploy/uninstall.sh [--root DIR] [--purge]
set -euo pipefail

root=""
purge=0
while [ $# -gt 0 ]; do
  case "$1" in
    --root) root="${2:-}"; shift 2 ;;
    --purge) purge=1; shift ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    *) echo "uninstall.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "uninstall.sh: must run as root" >&2; exit 1; }
in_root() { if [ -n "$root" ]; then chroot "$root" "$@"; else "$@"; fi; }

units="$root/usr/lib/systemd/system"
running=0
[ -z "$root" ] && [ -d /run/systemd/system ] && running=1
if [ "$running" -eq 1 ]; then
  systemctl disable --now capstan.target 2>/dev/null || true
  systemctl stop 'capstan-*.service' 2>/dev/null || true
elif [ -e "$units/capstan.target" ]; then
  in_root systemctl disable capstan.target 2>/dev/null || true
fi
rm -f "$units/capstan.target" "$units"/capstan-*.service
rm -rf "$units/capstan-.service.d" "$units"/capstan-*.service.d
rm -rf "$root/usr/lib/capstan" "$root/usr/share/doc/capstan" "$root/usr/share/capstan"
rm -f "$root/usr/bin/capstan" "$root/usr/lib/udev/rules.d/60-capstan.rules"
if [ "$purge" -eq 1 ]; then
  rm -rf "$root/etc/capstan" "$root/var/log/capstan"
  in_root getent passwd capstan >/dev/null && in_root userdel capstan
  in_root getent group capstan >/dev/null && in_root groupdel capstan
fi
[ "$running" -eq 1 ] && systemctl daemon-reload
echo "Capstan removed$([ "$purge" -eq 1 ] && echo ', configuration, logs and user too')"
