#!/usr/bin/env bash
# Refresh the pages' plotly.js: the npm registry's plotly.js basic bundle (scatter, bar
# and pie traces on cartesian axes: every plot the pages draw), vendored into
# pipeline/report/assets/ with its licence, and its version, tarball integrity and file
# hash recorded in pipeline/report/assets/vendored.json (tests/unit/report checks the
# file against that hash).
#
#     bash scripts/vendor-plotly-js.sh [VERSION]      # default: the recorded version
#
# Needs npm (Debian: apt-get install npm). Only a developer runs this; installing and
# running the pipeline never touch the network.
set -euo pipefail
cd "$(dirname "$0")/.."
assets=pipeline/report/assets
pkg=plotly.js-basic-dist-min
version="${1:-$(python3 -c 'import json; print(json.load(open("'$assets'/vendored.json"))["plotly.js"]["version"])')}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent "$pkg@$version" >/dev/null)
tgz="$work/$pkg-$version.tgz"
integrity="sha512-$(openssl dgst -sha512 -binary "$tgz" | base64 -w0)"
expected="$(npm view "$pkg@$version" dist.integrity)"
[ "$integrity" = "$expected" ] || { echo "integrity mismatch: $integrity != $expected" >&2; exit 1; }
tar -xzf "$tgz" -C "$work"
cp "$work/package/plotly-basic.min.js" "$assets/plotly-basic.min.js"
cp "$work/package/LICENSE" "$assets/plotly-basic.LICENSE"
sha="$(sha256sum "$assets/plotly-basic.min.js" | cut -d' ' -f1)"
python3 - "$assets/vendored.json" "$pkg" "$version" "$integrity" "$sha" <<'PY'
import json, sys
path, pkg, version, integrity, sha = sys.argv[1:]
doc = {"plotly.js": {
    "package": pkg, "version": version,
    "tarball": f"https://registry.npmjs.org/{pkg}/-/{pkg}-{version}.tgz",
    "integrity": integrity, "file": "plotly-basic.min.js", "sha256": sha,
    "license": "MIT (plotly-basic.LICENSE)"}}
with open(path, "w", encoding="utf-8") as f:
    json.dump(doc, f, indent=2)
    f.write("\n")
PY
echo "vendored $pkg $version ($sha)"
