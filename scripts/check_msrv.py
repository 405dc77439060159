#!/usr/bin/env python3
"""Checks that the minimum Rust version voxray states (Cargo.toml's
workspace rust-version, and README.md) is the real one: the highest
rust-version among the locked dependencies, and no older than what the
toolchain running CI has. Exits non-zero, naming the mismatch, otherwise."""
import json, re, subprocess, sys
from pathlib import Path

root = Path(__file__).resolve().parent.parent
cargo = (root / "Cargo.toml").read_text()
m = re.search(r'^rust-version\s*=\s*"([0-9.]+)"', cargo, re.M)
if not m:
    sys.exit("Cargo.toml: no workspace rust-version")
stated = m.group(1)
ver = lambda s: tuple(int(x) for x in s.split("."))
meta = json.loads(subprocess.check_output(
    ["cargo", "metadata", "--format-version", "1", "--locked"], cwd=root))
members = set(meta["workspace_members"])
deps = [(ver(p["rust_version"]), p["name"], p["version"]) for p in meta["packages"]
        if p.get("rust_version") and p["id"] not in members]
need, name, version = max(deps)
problems = []
if ver(stated) != need:
    problems.append(f"Cargo.toml states rust-version {stated}, but {name} {version} needs "
                    f"{'.'.join(map(str, need))}: state the real minimum")
readme = (root / "README.md").read_text()
if f"Rust toolchain ({stated} or newer)" not in readme:
    problems.append(f"README.md must say 'Rust toolchain ({stated} or newer)'")
rustc = subprocess.check_output(["rustc", "--version"], text=True).split()[1]
if ver(rustc.split("-")[0]) < ver(stated):
    problems.append(f"rustc {rustc} is older than the stated minimum {stated}")
if problems:
    sys.exit("\n".join(problems))
print(f"minimum Rust version {stated}: the highest any dependency needs ({name} {version}); rustc {rustc}")
