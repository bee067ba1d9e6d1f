#!/usr/bin/env bash
# Install clearance on a Debian-like cart computer (docs/deployment.md):
# build the release binaries, install them to /opt/clearance/bin, the config to
# /etc/clearance, create the `clearance` service user and install the systemd unit.
#
#   sudo deploy/install.sh [--realtime] [--no-build] [--bin-dir DIR] [--apt]
#                          [--no-user] [--no-systemd] [--enable]
#   DESTDIR=/tmp/stage deploy/install.sh --no-user --no-systemd   # staged install (packaging, tests)
#
# --realtime   also install the real-time drop-in (LimitRTPRIO, LimitMEMLOCK, CPUAffinity)
# --no-build   do not run cargo; take the binaries from --bin-dir (default target/release)
# --apt        apt-get install the build and runtime packages first (alsa-utils: aplay, the
#              player of the audible warning)
# --enable     systemctl enable --now clearance after installing
# An existing /etc/clearance/cart.toml is kept; the new one is written next to it as
# cart.toml.new. The credentials file is created once, empty, mode 0600.
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
destdir=${DESTDIR:-}
prefix=/opt/clearance
etc=/etc/clearance
unit_dir=/etc/systemd/system
realtime=0 build=1 apt=0 user=1 systemd=1 enable=0
bin_dir="$repo/target/release"
while [[ $# -gt 0 ]]; do
    case $1 in
        --realtime) realtime=1 ;;
        --no-build) build=0 ;;
        --bin-dir) bin_dir=$2; shift ;;
        --apt) apt=1 ;;
        --no-user) user=0 ;;
        --no-systemd) systemd=0 ;;
        --enable) enable=1 ;;
        -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
    esac
    shift
done

# Binaries of the pipeline; the simulators and the CLI come along for hardware-free checks.
binaries=(clearance-supervisor clearance-acquire clearance-fk clearance-distance clearance-infer
          clearance-alert clearance clearance-sim-gen3 clearance-sim-ndi)

if [[ -z $destdir && $EUID -ne 0 && ( $user == 1 || $systemd == 1 ) ]]; then
    echo "install.sh: run as root (sudo), or stage with DESTDIR=... --no-user --no-systemd" >&2
    exit 1
fi

if [[ $apt == 1 ]]; then
    apt-get update
    apt-get install -y build-essential pkg-config curl alsa-utils
fi

if [[ $build == 1 ]]; then
    # Build as the invoking user, not root, so target/ stays theirs (and their rustup's cargo,
    # which sudo's secure_path does not see, is used).
    as_user() {
        if [[ -n ${SUDO_USER:-} && $EUID -eq 0 ]]; then
            sudo -u "$SUDO_USER" -H bash -lc "cd $(printf '%q' "$repo") && $(printf '%q ' "$@")"
        else
            (cd "$repo" && "$@")
        fi
    }
    packages=()
    for b in "${binaries[@]}"; do
        # Package names match binary names, except the alert stage's (the package
        # clearance-alert is its library); skip any this checkout does not have.
        p=$b
        [[ $b == clearance-alert ]] && p=clearance-alert-stage
        if as_user cargo pkgid -q -p "$p" >/dev/null 2>&1; then
            packages+=(-p "$p")
        else
            echo "install.sh: no package $p in this checkout, skipped" >&2
        fi
    done
    as_user cargo build --release --locked "${packages[@]}"
fi

install -d "$destdir$prefix/bin" "$destdir$prefix/share/doc" "$destdir$prefix/share/models" \
    "$destdir$etc" "$destdir$etc/markers"
installed=0
for b in "${binaries[@]}"; do
    if [[ -x $bin_dir/$b ]]; then
        install -m 0755 "$bin_dir/$b" "$destdir$prefix/bin/$b"
        installed=$((installed + 1))
    else
        echo "install.sh: $bin_dir/$b not built, not installed" >&2
    fi
done
[[ $installed -gt 0 ]] || { echo "install.sh: no binaries found in $bin_dir" >&2; exit 1; }
[[ -x $destdir$prefix/bin/clearance-supervisor ]] || echo "install.sh: warning: no clearance-supervisor installed" >&2

if [[ -f $destdir$etc/cart.toml ]]; then
    install -m 0644 "$repo/config/cart.toml" "$destdir$etc/cart.toml.new"
    echo "install.sh: kept $etc/cart.toml; the shipped one is $etc/cart.toml.new"
else
    install -m 0644 "$repo/config/cart.toml" "$destdir$etc/cart.toml"
fi
if [[ ! -f $destdir$etc/credentials.env ]]; then
    install -m 0600 /dev/null "$destdir$etc/credentials.env"
    printf '# Kortex login of both arms (never logged). Uncomment and set:\n# KORTEX_USERNAME=admin\n# KORTEX_PASSWORD=...\n' \
        > "$destdir$etc/credentials.env"
fi
[[ -d $repo/models ]] && cp -r "$repo/models/." "$destdir$prefix/share/models/"
for d in deployment.md hardware.md recording.md; do
    [[ -f $repo/docs/$d ]] && install -m 0644 "$repo/docs/$d" "$destdir$prefix/share/doc/$d"
done
install -m 0755 "$repo/deploy/health-check.sh" "$destdir$prefix/bin/clearance-health-check"

if [[ $user == 1 ]]; then
    if ! id -u clearance >/dev/null 2>&1; then
        useradd --system --home-dir /var/lib/clearance --no-create-home \
            --shell /usr/sbin/nologin --comment "clearance pipeline" clearance
    fi
    getent group audio >/dev/null && usermod -aG audio clearance
    chown root:clearance "$destdir$etc/credentials.env"
    chmod 0640 "$destdir$etc/credentials.env"
fi

install -d "$destdir$unit_dir"
install -m 0644 "$repo/deploy/clearance.service" "$destdir$unit_dir/clearance.service"
if [[ $realtime == 1 ]]; then
    install -d "$destdir$unit_dir/clearance.service.d"
    install -m 0644 "$repo/deploy/realtime.conf" "$destdir$unit_dir/clearance.service.d/realtime.conf"
fi
if [[ $systemd == 1 ]]; then
    systemctl daemon-reload
    if [[ $enable == 1 ]]; then
        systemctl enable --now clearance.service
    fi
fi
echo "install.sh: installed $installed binaries to $destdir$prefix/bin; unit $unit_dir/clearance.service"
echo "  start: systemctl start clearance   logs: journalctl -u clearance -f   health: $prefix/bin/clearance-health-check"
echo "  sound: $prefix/bin/clearance-alert --config $etc/cart.toml --sound-test   (WARNING, then FAULT tone)"
