#!/usr/bin/python3
"""Copy every shared library the engine's compiled module needs, except the system's, beside it.

    bundle_libs.py MODULE LIBDIR [--patchelf PATH]

MODULE is the staged ``_core*.so`` (patched in place); LIBDIR (emptied first) receives the libraries. Run
by addon/CMakeLists.txt while it packs the add-on zip. Left to the system are glibc (libc, libm, libdl,
libpthread, librt, ld-linux and glibc's other libraries), libstdc++ and libgcc_s; everything else ``ldd``
lists for the module (OpenVDB, TBB, Imath, Blosc, Boost.Iostreams, log4cplus and the compression
libraries) is copied and renamed:

- Each copy's soname, and every DT_NEEDED (and version-needs) entry naming it, in the module and in the
  other copies, becomes ``sb_`` + the name without ``lib``: libopenvdb.so.10.0 -> sb_openvdb.so.10.0. The
  dynamic linker reuses an already loaded library whose soname matches a DT_NEEDED entry, whatever the
  run path says and from whichever scope it was loaded, so with the original names a libtbb.so.12 that
  Blender or another add-on had loaded first (another build, perhaps older) would be taken instead of
  ours; renamed, ours is always loaded (auditwheel renames for the same reason). What renaming cannot do
  is stop symbol interposition: symbols are looked up in the process's global scope first, so where the
  host executable itself links a library of the same name (Debian's Blender links libopenvdb.so.10.0,
  libtbb.so.12 and most of the others), the module's and the copies' references to the symbols that
  copy defines bind to it (LD_DEBUG=bindings shows it). On Debian that copy is the very file bundled
  here; elsewhere OpenVDB's symbols carry its version (openvdb::v10_0), and TBB and Imath keep their
  ABI within a soname.
- The new names are as long as the old ones so that they are written over the old strings in place.
  patchelf 0.14.3 (Debian 12's) appends a whole new copy of .dynstr for any string it adds, and
  libopenvdb's .dynstr is 22 MB: three edits took the library from 57 MB to 124 MB.
- Only the module gets a run path, RUNPATH ``$ORIGIN/<LIBDIR's name>``, and every bundled library is made
  a DT_NEEDED entry of it (``patchelf --add-needed``; one patchelf edit per invocation, as 0.14.3 mixes up
  the strings of several). The dynamic linker maps a module's DT_NEEDED entries, breadth first, before
  it looks at theirs, so all the copies are loaded from the module's run path first, and each copy's own
  DT_NEEDED entries then match an already loaded copy by soname: the copies need no run path of their
  own (adding one would mean the 22 MB growth above).
- libtbbmalloc.so.2, which libtbb opens with dlopen (by that name, from libtbb's own directory) for its
  scalable allocator, is copied under its own name: no DT_NEEDED entry names it, and renamed it would not
  be found. Without it TBB falls back to malloc.
- Each library's Debian copyright file goes to LIBDIR/licenses/<package>.copyright, and LIBDIR/BUNDLED.txt
  lists what was bundled: bundled file, original soname, Debian package and version.

Afterwards ``ldd`` must resolve every non-system dependency of the module inside LIBDIR, or this fails.
"""

import argparse
import os
import re
import shutil
import struct
import subprocess
import sys

# Left to the system: glibc's libraries, the C++ runtime and the vDSO. Matched against sonames.
SYSTEM = re.compile(
    r"^(linux-vdso|ld-linux-x86-64|libc|libm|libdl|libpthread|librt|libutil|libresolv|libanl|libmvec"
    r"|libBrokenLocale|libnsl|libthread_db|libstdc\+\+|libgcc_s)\.so(\.|$)")
# Opened with dlopen by name from the directory of the library that opens them, so bundled unrenamed.
DLOPENED = {"libtbb.so.12": ["libtbbmalloc.so.2"]}
PREFIX = "sb_"  # replaces "lib": the same length, so the names can be rewritten in place
LICENSES = "licenses"
LISTING = "BUNDLED.txt"


def bundled_name(soname):
    if not soname.startswith("lib"):
        sys.exit(f"bundle_libs: {soname} does not start with 'lib'; no same-length name for it")
    return PREFIX + soname[3:]


def is_system(soname):
    return SYSTEM.match(soname) is not None


def ldd(path):
    """[(soname, resolved path)] of every library ``path`` loads, direct and indirect, as ldd says."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("LD_")}
    out = subprocess.run(["ldd", path], capture_output=True, text=True, check=True, env=env).stdout
    found = []
    for line in out.splitlines():
        name, arrow, rest = line.strip().partition("=>")
        if not arrow:  # the vDSO and the dynamic linker itself: "name (0x...)"
            continue
        name, rest = name.strip(), rest.strip()
        if rest.startswith("not found"):
            sys.exit(f"bundle_libs: {path} needs {name}, which ldd does not find")
        found.append((name, rest.split(" (")[0]))
    return found


def dynamic_entries(path):
    """{"NEEDED": [...], "SONAME": [...], "RUNPATH": [...], "RPATH": [...]} of one ELF file (readelf -d)."""
    out = subprocess.run(["readelf", "-d", path], capture_output=True, text=True, check=True).stdout
    entries = {"NEEDED": [], "SONAME": [], "RUNPATH": [], "RPATH": []}
    for tag, value in re.findall(r"\((NEEDED|SONAME|RUNPATH|RPATH)\)\s+[^\[]*\[([^\]]*)\]", out):
        entries[tag].append(value)
    return entries


# ---- renaming in place ----------------------------------------------------------------------------
DT_NEEDED, DT_STRTAB, DT_SONAME, DT_RPATH, DT_RUNPATH = 1, 5, 14, 15, 29
DT_VERDEF, DT_VERDEFNUM, DT_VERNEED, DT_VERNEEDNUM = 0x6FFFFFFC, 0x6FFFFFFD, 0x6FFFFFFE, 0x6FFFFFFF
PT_LOAD, PT_DYNAMIC, SHT_DYNSYM = 1, 2, 11


def rename_in_place(path, renames):
    """Rewrite, in ``path``'s .dynstr, each library name in ``renames`` (old -> new of the same length)
    that the soname, a DT_NEEDED entry or a version entry refers to. Returns the names rewritten."""
    with open(path, "rb") as f:
        data = bytearray(f.read())
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        sys.exit(f"bundle_libs: {path} is not a 64-bit little-endian ELF file")

    def u16(o): return struct.unpack_from("<H", data, o)[0]
    def u32(o): return struct.unpack_from("<I", data, o)[0]
    def u64(o): return struct.unpack_from("<Q", data, o)[0]

    phoff, shoff, phentsize, phnum, shentsize, shnum = u64(0x20), u64(0x28), u16(0x36), u16(0x38), u16(0x3A), u16(0x3C)
    loads, dynamic = [], None
    for i in range(phnum):
        p = phoff + i * phentsize
        kind, offset, vaddr, filesz = u32(p), u64(p + 8), u64(p + 16), u64(p + 32)
        if kind == PT_LOAD:
            loads.append((vaddr, offset, filesz))
        elif kind == PT_DYNAMIC:
            dynamic = (offset, filesz)

    def file_offset(vaddr):
        for start, offset, size in loads:
            if start <= vaddr < start + size:
                return offset + vaddr - start
        sys.exit(f"bundle_libs: {path}: address {vaddr:#x} is in no loaded segment")

    tags = []
    for o in range(dynamic[0], dynamic[0] + dynamic[1], 16):
        tag, value = struct.unpack_from("<qQ", data, o)
        if tag == 0:
            break
        tags.append((tag, value))
    one = dict(tags)
    strtab = file_offset(one[DT_STRTAB])

    # Every reference into .dynstr, and the ones that name a library (those are rewritten).
    names = [v for t, v in tags if t in (DT_NEEDED, DT_SONAME)]
    references = [v for t, v in tags if t in (DT_NEEDED, DT_SONAME, DT_RPATH, DT_RUNPATH)]
    if DT_VERNEED in one:
        entry = file_offset(one[DT_VERNEED])
        for _ in range(one[DT_VERNEEDNUM]):  # Elf64_Verneed: version, cnt, file, aux, next
            count, file_name, aux, following = u16(entry + 2), u32(entry + 4), u32(entry + 8), u32(entry + 12)
            names.append(file_name)
            references.append(file_name)
            a = entry + aux
            for _ in range(count):  # Elf64_Vernaux: hash, flags, other, name, next
                references.append(u32(a + 8))
                a += u32(a + 12)
            entry += following
    if DT_VERDEF in one:
        entry = file_offset(one[DT_VERDEF])
        for _ in range(one[DT_VERDEFNUM]):  # Elf64_Verdef: version, flags, ndx, cnt, hash, aux, next
            count, aux, following = u16(entry + 6), u32(entry + 12), u32(entry + 16)
            a = entry + aux
            for _ in range(count):  # Elf64_Verdaux: name, next
                names.append(u32(a))
                references.append(u32(a))
                a += u32(a + 4)
            entry += following
    for i in range(shnum):
        s = shoff + i * shentsize
        if u32(s + 4) == SHT_DYNSYM:
            offset, size, entsize = u64(s + 24), u64(s + 32), u64(s + 56)
            references.extend(u32(offset + k) for k in range(0, size, entsize))

    def string(o):
        start = strtab + o
        return data[start:data.index(0, start)].decode()

    done, writes = set(), []
    for o in sorted(set(names)):
        old = string(o)
        if old not in renames:
            continue
        new = renames[old]
        assert len(new) == len(old), (old, new)
        # The rewrite changes only the first len(PREFIX) bytes; no other string may share them: none may
        # end in this one (tail merging) or begin inside that prefix.
        if o > 0 and data[strtab + o - 1] != 0:
            sys.exit(f"bundle_libs: {path}: '{old}' is the tail of a longer string; not rewritten")
        if any(o < r < o + len(PREFIX) for r in references):
            sys.exit(f"bundle_libs: {path}: a string starts inside '{old}'; not rewritten")
        writes.append((strtab + o, new.encode()))
        done.add(old)
    with open(path, "r+b") as f:  # only the renamed strings: the file is otherwise left as it was
        for offset, text in writes:
            f.seek(offset)
            f.write(text)
    return done


# ---- licences ---------------------------------------------------------------------------------------
def debian_packages(paths):
    """{path: (package, version)} of the Debian packages owning the library files, from one dpkg-query
    (each call reads every package's file list). Debian 12 records some libraries under /lib and most
    under /usr/lib (the merged /usr makes both one file), so both spellings are asked."""
    spellings = {}
    for path in paths:
        for p in (os.path.realpath(path), path):
            spellings.setdefault(p, path)
            if p.startswith("/usr/lib/"):
                spellings.setdefault(p[len("/usr"):], path)
            elif p.startswith("/lib/"):
                spellings.setdefault("/usr" + p, path)
    # Exit status 1 when some spelling is owned by no package, as most are: the output is what counts.
    out = subprocess.run(["dpkg-query", "-S", *spellings], capture_output=True, text=True).stdout
    owners = {}
    for line in out.splitlines():
        package, _, owned = line.partition(": ")
        if owned in spellings:
            owners[spellings[owned]] = package.split(":")[0]
    found = {}
    for path in paths:
        if path not in owners:
            sys.exit(f"bundle_libs: no Debian package owns {path}, so its licence cannot be shipped with it")
        version = subprocess.run(["dpkg-query", "-W", "-f=${Version}", owners[path]], capture_output=True,
                                 text=True, check=True).stdout.strip()
        found[path] = (owners[path], version)
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module")
    parser.add_argument("libdir")
    parser.add_argument("--patchelf", default=shutil.which("patchelf") or "patchelf")
    args = parser.parse_args()
    module, libdir = os.path.abspath(args.module), os.path.abspath(args.libdir)
    if dynamic_entries(module)["RUNPATH"] or any(n.startswith(PREFIX) for n in dynamic_entries(module)["NEEDED"]):
        sys.exit(f"bundle_libs: {module} is already patched; give it a fresh copy of the built module")

    libraries = {soname: path for soname, path in ldd(module) if not is_system(soname)}
    dlopened = set()
    for soname in list(libraries):
        for extra in DLOPENED.get(soname, []):
            path = os.path.join(os.path.dirname(libraries[soname]), extra)
            if not os.path.exists(path):
                sys.exit(f"bundle_libs: {soname} opens {extra} at run time, and there is no {path}")
            if any(not is_system(dependency) for dependency, _ in ldd(path)):
                sys.exit(f"bundle_libs: {extra} needs more than system libraries: {ldd(path)}")
            libraries[extra] = path
            dlopened.add(extra)
    renames = {soname: bundled_name(soname) for soname in libraries if soname not in dlopened}

    shutil.rmtree(libdir, ignore_errors=True)
    os.makedirs(os.path.join(libdir, LICENSES))
    listing = []
    packages = debian_packages(list(libraries.values()))
    for soname, path in sorted(libraries.items()):
        name = renames.get(soname, soname)
        copy = os.path.join(libdir, name)
        shutil.copyfile(path, copy)  # the file itself, not a symbolic link to it
        os.chmod(copy, 0o755)
        rename_in_place(copy, renames)
        entries = dynamic_entries(copy)
        if entries["SONAME"] != [name] or any(n in renames for n in entries["NEEDED"]):
            sys.exit(f"bundle_libs: {copy} was not renamed: {entries}")
        package, version = packages[path]
        source = f"/usr/share/doc/{package}/copyright"
        if not os.path.exists(source):
            sys.exit(f"bundle_libs: {package} ships no {source}")
        shutil.copyfile(source, os.path.join(libdir, LICENSES, f"{package}.copyright"))
        listing.append(f"{name} {soname} {package} {version}")

    rename_in_place(module, renames)
    direct = set(dynamic_entries(module)["NEEDED"])
    add = [a for s in sorted(renames) if renames[s] not in direct for a in ("--add-needed", renames[s])]
    if add:
        subprocess.run([args.patchelf, *add, module], check=True)
    rpath = f"$ORIGIN/{os.path.relpath(libdir, os.path.dirname(module))}"
    subprocess.run([args.patchelf, "--set-rpath", rpath, module], check=True)
    entries = dynamic_entries(module)
    if entries["RUNPATH"] != [rpath] or set(entries["NEEDED"]) & set(renames) or \
            not set(renames.values()) <= set(entries["NEEDED"]):
        sys.exit(f"bundle_libs: {module} was not patched as meant: {entries}")
    with open(os.path.join(libdir, LISTING), "w") as f:
        f.write("# bundled file, original soname, Debian package, version (written by addon/bundle_libs.py)\n")
        f.write("".join(line + "\n" for line in listing))

    # On this machine the system's copies are still there, so this shows only that none of them is used
    # (blender_tests/test_addon_zip.py loads the module with them hidden).
    for soname, path in ldd(module):
        if not is_system(soname) and os.path.dirname(os.path.realpath(path)) != os.path.realpath(libdir):
            sys.exit(f"bundle_libs: after patching, {module} still loads {soname} from {path}")
    size = sum(os.path.getsize(os.path.join(libdir, renames.get(s, s))) for s in libraries)
    print(f"bundle_libs: {len(libraries)} libraries ({size / 1e6:.1f} MB) in {libdir}")


if __name__ == "__main__":
    main()
