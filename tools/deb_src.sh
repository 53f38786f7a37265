#!/usr/bin/env bash
# Source-package entries for the archives this machine already uses: every
# enabled `deb` entry of APT_DIR's sources (sources.list, sources.list.d/*.list
# one-line entries, sources.list.d/*.sources deb822 stanzas) is copied as a
# `deb-src` entry with the same URIs, suites, components and options, so
# `apt-get source` works wherever the machine takes its Debian packages from.
#
#   bash tools/deb_src.sh APT_DIR OUT_DIR
#
# Writes OUT_DIR/cbla-src.list (one-line entries) and/or
# OUT_DIR/cbla-src.sources (deb822 stanzas), only those that have entries;
# a previous cbla-src.* is neither read nor kept. Entries that already have
# their deb-src twin are skipped. Exit status 1 if there is no deb entry at all.
set -euo pipefail
APT_DIR=${1:?usage: deb_src.sh APT_DIR OUT_DIR}
OUT_DIR=${2:?usage: deb_src.sh APT_DIR OUT_DIR}

one_line=()
[[ -f $APT_DIR/sources.list ]] && one_line+=("$APT_DIR/sources.list")
deb822=()
for f in "$APT_DIR"/sources.list.d/*.list "$APT_DIR"/sources.list.d/*.sources; do
  [[ -f $f ]] || continue
  case $(basename "$f") in cbla-src.*) continue ;; esac
  if [[ $f == *.list ]]; then one_line+=("$f"); else deb822+=("$f"); fi
done

# One-line format: "deb [options] uri suite [component...]" -> "deb-src ...".
list_entries=""
if ((${#one_line[@]})); then
  list_entries=$(awk '
    { sub(/#.*/, ""); sub(/^[ \t]+/, ""); sub(/[ \t]+$/, "") }
    $1 == "deb"     { rest = substr($0, 4); sub(/^[ \t]+/, "", rest); want[rest] = 1; order[n++] = rest }
    $1 == "deb-src" { rest = substr($0, 8); sub(/^[ \t]+/, "", rest); have[rest] = 1 }
    END { for (i = 0; i < n; i++) if (!have[order[i]] && !done[order[i]]++) print "deb-src " order[i] }
  ' "${one_line[@]}")
fi

# deb822: one stanza per paragraph; a stanza whose Types has deb but not
# deb-src, and that is not "Enabled: no", is copied with Types: deb-src.
# Continuation lines (a leading blank, e.g. an inline Signed-By key) stay
# with their field.
sources_entries=""
if ((${#deb822[@]})); then
  sources_entries=$(awk '
    BEGIN { RS = ""; FS = "\n" }
    {
      types = ""; enabled = "yes"; body = ""
      for (i = 1; i <= NF; i++) {
        line = $i
        if (line ~ /^#/) continue
        if (line ~ /^[Tt]ypes:/) { types = " " substr(line, 7) " "; gsub(/[ \t]+/, " ", types); continue }
        if (line ~ /^[Ee]nabled:/) { enabled = tolower(substr(line, 9)); gsub(/[ \t]/, "", enabled) }
        body = body line "\n"
      }
      if (types ~ / deb / && types !~ / deb-src / && enabled != "no") {
        if (out++) printf "\n"
        printf "Types: deb-src\n%s", body
      }
    }
  ' "${deb822[@]}")
fi

rm -f "$OUT_DIR/cbla-src.list" "$OUT_DIR/cbla-src.sources"
[[ -n $list_entries ]] && printf '%s\n' "$list_entries" >"$OUT_DIR/cbla-src.list"
[[ -n $sources_entries ]] && printf '%s\n' "$sources_entries" >"$OUT_DIR/cbla-src.sources"
if [[ -z $list_entries && -z $sources_entries ]]; then
  echo "deb_src: no deb entry without its deb-src twin in $APT_DIR's sources" >&2
  exit 1
fi
