#!/usr/bin/env bash
# Builds an aarch64 sysroot from Debian 12's arm64 packages: toolchain/packages-arm64.txt plus
# the packages holding every shared library those need at run time (followed through
# DT_NEEDED). The .debs are unpacked into SYSROOT (merged /usr, as on Raspberry Pi OS bookworm);
# nothing is installed into the machine's dpkg database, so no amd64 package is touched.
#   toolchain/arm64-sysroot.sh SYSROOT
# Needs apt to know the arm64 architecture (`dpkg --add-architecture arm64 && apt-get update`,
# done here when run as root). Exits 77 when the arm64 packages cannot be had.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
sysroot=${1:?usage: arm64-sysroot.sh SYSROOT}
list=$root/toolchain/packages-arm64.txt
stamp=$sysroot/.fathom-sysroot
triplet=aarch64-linux-gnu

if [[ -f $stamp && $stamp -nt $list && $stamp -nt $0 ]]; then
  exit 0
fi

skip() {
  echo "arm64-sysroot: SKIPPED: $*" >&2
  exit 77
}

# apt must list arm64 packages (the download needs no installed arm64 package at all).
if ! dpkg --print-foreign-architectures | grep -qx arm64; then
  [[ $(id -u) -eq 0 ]] || skip "apt does not know arm64; run: sudo dpkg --add-architecture arm64 && sudo apt-get update"
  dpkg --add-architecture arm64
fi
if ! apt-cache show libc6:arm64 >/dev/null 2>&1; then
  [[ $(id -u) -eq 0 ]] || skip "no arm64 package lists; run: sudo apt-get update"
  apt-get update -qq || skip "apt-get update failed"
  apt-cache show libc6:arm64 >/dev/null 2>&1 || skip "the package sources have no arm64 packages"
fi

# Start afresh, keeping the downloaded .debs.
debs=$sysroot/.debs
mkdir -p "$debs"
find "$sysroot" -mindepth 1 -maxdepth 1 ! -name .debs -exec rm -rf {} +
mkdir -p "$sysroot/usr/lib" "$sysroot/usr/bin" "$sysroot/usr/sbin" "$sysroot/etc"
for d in lib bin sbin; do ln -s "usr/$d" "$sysroot/$d"; done
unpacked=()

# Downloads and unpacks one arm64 package, folding /lib, /bin, /sbin into /usr (merged /usr).
unpack() {
  local pkg=$1 deb tmp
  deb=$(ls "$debs/${pkg}"_*_{arm64,all}.deb 2>/dev/null | head -n 1) || true
  if [[ -z $deb ]]; then
    # pkg:arm64, or pkg alone for an architecture-independent package (libeigen3-dev)
    (cd "$debs" && { apt-get download -qq "$pkg:arm64" || apt-get download -qq "$pkg"; } \
      >/dev/null 2>&1) || skip "apt-get download $pkg:arm64 failed"
    deb=$(ls "$debs/${pkg}"_*_{arm64,all}.deb 2>/dev/null | head -n 1) || true
  fi
  [[ -n $deb ]] || skip "apt-get download $pkg:arm64 left no .deb"
  tmp=$(mktemp -d)
  dpkg-deb -X "$deb" "$tmp" | sed -e 's|^\./||' -e 's|^\(lib\|bin\|sbin\)/|usr/\1/|' \
    >"$debs/$pkg.files"
  for d in lib bin sbin; do
    if [[ -d $tmp/$d && ! -L $tmp/$d ]]; then
      mkdir -p "$tmp/usr/$d"
      cp -a "$tmp/$d/." "$tmp/usr/$d/"
      rm -rf "${tmp:?}/$d"
    fi
  done
  rm -rf "$tmp/usr/share/doc" "$tmp/usr/share/man" "$tmp/usr/share/locale"
  # Absolute symlinks (libz.so -> /lib/...) would point into the host: make them relative.
  local link target
  while IFS= read -r link; do
    target=$(readlink "$tmp/$link")
    [[ $target == /* ]] || continue
    target=$(sed -E 's:^/(lib|bin|sbin)/:/usr/\1/:' <<<"$target")
    ln -sfn "$(realpath -s -m --relative-to="/$(dirname "$link")" "$target")" "$tmp/$link"
  done < <(cd "$tmp" && find . -type l -printf '%P\n')
  cp -a "$tmp/." "$sysroot/"
  rm -rf "$tmp"
  unpacked+=("$pkg")
}

# Shared objects of a package: where to start following DT_NEEDED (not the compiler's
# libgcc-12-dev links to sanitizer runtimes, which nothing here uses).
shared_objects() {
  grep -E "\.so(\.[0-9]+)*$" "$debs/$1.files" | grep -v '^usr/lib/gcc/' | sed "s|^|$sysroot/|" ||
    true
}

libdir=$sysroot/usr/lib/$triplet
queue=()
while read -r pkg flag; do
  [[ -n $pkg && $flag != host ]] || continue
  unpack "$pkg"
  [[ $flag == nodeps ]] || mapfile -t -O "${#queue[@]}" queue < <(shared_objects "$pkg")
done < <(sed -e 's/#.*//' "$list" | awk 'NF')

# Follows DT_NEEDED until every library has its dependencies in the sysroot. The package that
# holds a soname is found through the host's amd64 package of the same name (Debian names a
# library package the same on every architecture; the amd64 build tree has them installed).
# soname -> package, from the host's dpkg file lists (one pass: dpkg -S per soname is slow).
declare -A host_pkg=()
while IFS= read -r line; do  # /var/lib/dpkg/info/PKG[:ARCH].list:PATH
  pkg=${line%%.list:*}
  pkg=${pkg##*/}
  soname=${line##*/}
  [[ -n ${host_pkg[$soname]:-} || $pkg == *-cross ]] || host_pkg[$soname]=${pkg%:*}
done < <(grep -E "^(/usr)?/lib/($(uname -m)-linux-gnu/)?([^/]+/)?lib[^/]*\.so(\.[0-9]+)*$" \
  -H /var/lib/dpkg/info/*.list)

# Brings in the package holding SONAME unless the sysroot has it; queues its shared objects.
need() {
  local soname=$1 from=$2 found pkg
  [[ -e $libdir/$soname || -e $sysroot/usr/lib/$soname ]] && return 0
  found=$(find "$sysroot/usr/lib" -name "$soname" -print -quit)
  if [[ -z $found ]]; then
    pkg=${host_pkg[$soname]:-}
    [[ -n $pkg ]] ||
      skip "no package found for $soname (needed by $from); is toolchain/install-deps.sh done?"
    unpack "$pkg"
    mapfile -t -O "${#queue[@]}" queue < <(shared_objects "$pkg")
    found=$(find "$sysroot/usr/lib" -name "$soname" -print -quit)
    [[ -n $found ]] || skip "$pkg:arm64 has no $soname (needed by $from)"
  fi
  # A library in a subfolder chosen by update-alternatives (atlas/libblas.so.3): link it.
  [[ -e $libdir/$soname || -e $sysroot/usr/lib/$soname ]] ||
    ln -s "$(realpath -s --relative-to="$libdir" "$found")" "$libdir/$soname"
}

declare -A seen=()
while ((${#queue[@]})); do
  so=${queue[-1]}
  unset 'queue[-1]'
  [[ -n ${seen[$so]:-} ]] && continue
  seen[$so]=1
  # A -dev package's libfoo.so points at the runtime package's libfoo.so.N: fetch that.
  if [[ -L $so && ! -e $so ]]; then
    need "$(basename "$(readlink "$so")")" "${so#"$sysroot"}"
    queue+=("$so")
    unset "seen[$so]"
    [[ -e $so ]] || skip "${so#"$sysroot"} points nowhere"
    continue
  fi
  readelf -h "$so" 2>/dev/null | grep -q 'Machine:.*AArch64' || continue  # not linker scripts
  while read -r soname; do
    need "$soname" "${so#"$sysroot"}"
  done < <(readelf -d "$so" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
done

# What the -dev packages' maintainer scripts would do (nothing of theirs runs here):
# update-alternatives' libblas.so / liblapack.so links from the reference BLAS and LAPACK's
# subfolders into the library folder.
for so in "$libdir"/blas/*.so "$libdir"/lapack/*.so; do
  [[ -e $so && ! -e $libdir/$(basename "$so") ]] &&
    ln -s "$(basename "$(dirname "$so")")/$(basename "$so")" "$libdir/$(basename "$so")"
done
# An exported CMake target naming a library by its absolute path (CeresTargets.cmake:
# /usr/lib/aarch64-linux-gnu/liblapack.so) would point into the host: prefix the sysroot.
grep -rlE ';/usr/lib/' "$libdir/cmake" 2>/dev/null | while IFS= read -r f; do
  sed -i 's|;/usr/lib/|;${CMAKE_SYSROOT}/usr/lib/|g' "$f"
done

rm -rf "$debs"/*.files
echo "arm64-sysroot: ${#unpacked[@]} packages in $sysroot ($(du -sh --exclude=.debs "$sysroot" | cut -f1)," \
  "downloads $(du -sh "$debs" | cut -f1))"
touch "$stamp"
