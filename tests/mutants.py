"""A deterministic generator of broken inputs: mutations of valid system files, CSV tables, mappings, SSPs.

Used by tests/test_mutants.py. Every mutant is named ``<seed>/<mutator>/<site>`` from what it changes
(not from a counter), so a name stays the same when other mutators are added, and a list of known
failures can refer to it. The random choices come from ``random.Random("<SEED>:<seed file>:<mutator>")``.

    python tests/mutants.py [SEED_FILE]      # print the mutant names (and sizes) it generates
"""

from __future__ import annotations

import io
import random
import re
import sys
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

SEED = 12   # the number

#: wrong-typed TOML values; each replaces a value of another type
WRONG_VALUES = ['"abc"', "5", "-1", "0", "true", "[1, 2]", "{ x = 1 }", "nan", "inf", "1e300", '""', "[]",
                "-0.001", "2.5"]
#: bad CSV cells
BAD_CELLS = ["abc", "nan", "", "1,5", "1e999", "-inf", "0x10", "1_0", '"', "1.2.3"]

_KEY_VALUE = re.compile(r'(?m)^([ \t]*)([A-Za-z_][\w.-]*|"[^"\n]*")([ \t]*=[ \t]*)(.*?)([ \t]*(?:#.*)?)$')
_INLINE_PAIR = re.compile(r'([{,][ \t]*)([A-Za-z_][\w-]*)([ \t]*=[ \t]*)([^,}\n]+?)([ \t]*)(?=[,}])')
_STRING = re.compile(r'"([^"\\\n]{2,})"')
_HEADER = re.compile(r"(?m)^[ \t]*\[\[?[^\]\n]+\]\]?[ \t]*(?:#.*)?$")


@dataclass(frozen=True)
class Mutant:
    name: str
    data: bytes


def _typo(word: str, rng: random.Random) -> str:
    """A misspelling: a letter dropped, doubled or two swapped (never the word itself)."""
    if len(word) < 2:
        return word + "x"
    for _ in range(10):
        i = rng.randrange(len(word) - 1)
        how = rng.choice(("drop", "double", "swap"))
        if how == "drop":
            out = word[:i] + word[i + 1:]
        elif how == "double":
            out = word[:i] + word[i] + word[i:]
        else:
            out = word[:i] + word[i + 1] + word[i] + word[i + 2:]
        if out != word:
            return out
    return word + "x"


def _sample(items: list, k: int, rng: random.Random) -> list:
    return items if len(items) <= k else rng.sample(items, k)


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _whole_file(stem: str, text: str, rng: random.Random) -> Iterator[Mutant]:
    """Mutations of any file: empty, blank, garbage, wrong encoding, truncated, corrupted."""
    raw = text.encode()
    yield Mutant(f"{stem}/empty", b"")
    yield Mutant(f"{stem}/blank", b" \n\n\t\n")
    yield Mutant(f"{stem}/garbage", bytes(rng.randrange(256) for _ in range(300)))
    yield Mutant(f"{stem}/utf16", text.encode("utf-16"))
    yield Mutant(f"{stem}/nul", raw[: len(raw) // 2] + b"\0" + raw[len(raw) // 2:])
    for frac in (0.1, 0.5, 0.93):
        yield Mutant(f"{stem}/truncate@{frac}", raw[: int(len(raw) * frac)])
    for n in range(2):
        data = bytearray(raw)
        for _ in range(4):
            data[rng.randrange(len(data))] = rng.randrange(256)
        yield Mutant(f"{stem}/corrupt#{n}", bytes(data))


def toml_mutants(stem: str, text: str, per_mutator: int = 4) -> Iterator[Mutant]:
    """Deleted keys and tables, wrong types, misspelt keys and names, swapped values, duplicates."""
    def rng(what: str) -> random.Random:
        return random.Random(f"{SEED}:{stem}:{what}")

    yield from _whole_file(stem, text, rng("whole"))
    pairs = list(_KEY_VALUE.finditer(text))
    inline = list(_INLINE_PAIR.finditer(text))
    for m in _by_name(pairs, 2, rng("delete_key")):
        yield Mutant(f"{stem}/delete_key:{m.group(2)}@{_line_of(text, m.start())}",
                     (text[: m.start()] + text[m.end():]).encode())
    headers = list(_HEADER.finditer(text))
    for k, h in _sample(list(enumerate(headers)), per_mutator, rng("delete_table")):
        end = headers[k + 1].start() if k + 1 < len(headers) else len(text)
        yield Mutant(f"{stem}/delete_table:{h.group().strip()}@{_line_of(text, h.start())}",
                     (text[: h.start()] + text[end:]).encode())
    r = rng("wrong_type")
    for m in _by_name(pairs + inline, 2, r):
        for value in r.sample([v for v in WRONG_VALUES if v != m.group(4).strip()], 2):
            yield Mutant(f"{stem}/wrong_type:{m.group(2)}={value}@{_line_of(text, m.start())}",
                         (text[: m.start(4)] + value + text[m.end(4):]).encode())
    r = rng("misspell_key")
    for m in _by_name(pairs + inline, 2, r):
        yield Mutant(f"{stem}/misspell_key:{m.group(2)}@{_line_of(text, m.start())}",
                     (text[: m.start(2)] + _typo(m.group(2), r) + text[m.end(2):]).encode())
    strings = [m for m in _STRING.finditer(text) if not _in_comment(text, m.start())]
    r = rng("misspell_name")
    for m in _sample(strings, 2 * per_mutator, r):
        yield Mutant(f"{stem}/misspell_name:{m.group(1)}@{_line_of(text, m.start())}",
                     (text[: m.start(1)] + _typo(m.group(1), r) + text[m.end(1):]).encode())
    r = rng("swap")
    for _ in range(per_mutator):
        if len(strings) < 2:
            break
        a, b = sorted(r.sample(strings, 2), key=lambda m: m.start())
        if a.group(1) == b.group(1):
            continue
        swapped = (text[: a.start(1)] + b.group(1) + text[a.end(1): b.start(1)] + a.group(1) + text[b.end(1):])
        yield Mutant(f"{stem}/swap:{a.group(1)}<->{b.group(1)}", swapped.encode())
    for m in _sample(pairs, 2, rng("duplicate_key")):
        yield Mutant(f"{stem}/duplicate_key:{m.group(2)}@{_line_of(text, m.start())}",
                     (text[: m.end()] + "\n" + m.group(0).strip() + text[m.end():]).encode())
    r = rng("table_as_value")
    for k, h in _table_sites(headers):   # the table replaced by a value: `experiment = 5` at the top
        end = headers[k + 1].start() if k + 1 < len(headers) else len(text)
        name = h.group().strip().strip("[]")
        value = r.choice(["5", '"abc"', "[]", "true"])
        rest = text[: h.start()] + text[end:]
        if h.group().strip().startswith("[["):   # every table of the array goes
            rest = re.sub(rf"(?ms)^[ \t]*\[\[{re.escape(name)}\]\].*?(?=^[ \t]*\[|\Z)", "", text)
        yield Mutant(f"{stem}/table_as_value:{name}={value}", (f"{name} = {value}\n" + rest).encode())
    arrays = [(k, h) for k, h in enumerate(headers) if h.group().strip().startswith("[[")]
    for k, h in _sample(arrays, 2, rng("duplicate_block")):
        end = headers[k + 1].start() if k + 1 < len(headers) else len(text)
        yield Mutant(f"{stem}/duplicate_block:{h.group().strip()}@{_line_of(text, h.start())}",
                     (text[:end] + "\n" + text[h.start():end] + text[end:]).encode())


def _table_sites(headers: list) -> list:
    """One header per distinct table name (the first of an array of tables)."""
    seen: dict[str, tuple] = {}
    for k, h in enumerate(headers):
        seen.setdefault(h.group().strip(), (k, h))
    return [seen[name] for name in sorted(seen)]


def _in_comment(text: str, pos: int) -> bool:
    start = text.rfind("\n", 0, pos) + 1
    return "#" in text[start:pos]


def csv_mutants(stem: str, text: str, per_mutator: int = 3) -> Iterator[Mutant]:
    """Rows of the wrong width, other separators and decimal marks, bad cells, time out of order."""
    def rng(what: str) -> random.Random:
        return random.Random(f"{SEED}:{stem}:{what}")

    yield from _whole_file(stem, text, rng("whole"))
    lines = text.splitlines()
    header, rows = lines[0], lines[1:]
    width = len(header.split(","))

    def joined(new_rows: list[str], new_header: str | None = None) -> bytes:
        return ("\n".join([header if new_header is None else new_header] + new_rows) + "\n").encode()

    def with_cell(i: int, j: int, cell: str) -> list[str]:
        cells = rows[i].split(",")
        cells[j] = cell
        return rows[:i] + [",".join(cells)] + rows[i + 1:]

    r = rng("cells")
    for _ in range(2 * per_mutator):
        i, j, cell = r.randrange(len(rows)), r.randrange(width), r.choice(BAD_CELLS)
        yield Mutant(f"{stem}/bad_cell:{cell!r}@{i + 2}:{j + 1}", joined(with_cell(i, j, cell)))
    for i in _sample(list(range(len(rows))), per_mutator, rng("short")):
        yield Mutant(f"{stem}/short_row@{i + 2}", joined(rows[:i] + [rows[i].rsplit(",", 1)[0]] + rows[i + 1:]))
    for i in _sample(list(range(len(rows))), per_mutator, rng("long")):
        yield Mutant(f"{stem}/long_row@{i + 2}", joined(rows[:i] + [rows[i] + ",0.5"] + rows[i + 1:]))
    yield Mutant(f"{stem}/decimal_commas", joined([row.replace(".", ",") for row in rows]))
    yield Mutant(f"{stem}/semicolons", joined([row.replace(",", ";") for row in rows], header.replace(",", ";")))
    yield Mutant(f"{stem}/semicolons_decimal_commas",
                 joined([row.replace(",", ";").replace(".", ",") for row in rows], header.replace(",", ";")))
    yield Mutant(f"{stem}/tabs", joined([row.replace(",", "\t") for row in rows], header.replace(",", "\t")))
    yield Mutant(f"{stem}/trailing_commas", joined([row + "," for row in rows]))
    yield Mutant(f"{stem}/no_header", joined(rows[1:], rows[0]))
    yield Mutant(f"{stem}/header_only", (header + "\n").encode())
    yield Mutant(f"{stem}/quoted", joined([",".join(f'"{c}"' for c in row.split(",")) for row in rows]))
    names = header.split(",")
    r = rng("header")
    for j in _sample(list(range(width)), per_mutator, r):
        typo = names[:j] + [_typo(names[j], r)] + names[j + 1:]
        yield Mutant(f"{stem}/misspell_column:{names[j]}", joined(rows, ",".join(typo)))
    if width > 2:
        yield Mutant(f"{stem}/duplicate_column:{names[1]}", joined(rows, ",".join([names[0], names[1], names[1]]
                                                                                  + names[3:])))
        yield Mutant(f"{stem}/swap_columns:{names[0]}<->{names[1]}",
                     joined(rows, ",".join([names[1], names[0]] + names[2:])))
    if len(rows) > 2:
        for i in _sample(list(range(len(rows) - 1)), per_mutator, rng("swap_rows")):
            swapped = rows[:i] + [rows[i + 1], rows[i]] + rows[i + 2:]
            yield Mutant(f"{stem}/swap_rows@{i + 2}", joined(swapped))
        i = rng("triple").randrange(len(rows))
        yield Mutant(f"{stem}/triple_row@{i + 2}", joined(rows[:i] + [rows[i]] * 3 + rows[i + 1:]))
        yield Mutant(f"{stem}/blank_lines", joined([row if k % 2 else row + "\n" for k, row in enumerate(rows)]))


def _by_name(matches: list, group: int, rng: random.Random) -> list:
    """One match per distinct name (``group``): every kind of key or attribute gets its mutations."""
    names: dict[str, list] = {}
    for m in matches:
        names.setdefault(m.group(group), []).append(m)
    return [rng.choice(found) for _, found in sorted(names.items())]


def xml_mutants(stem: str, text: str, per_mutator: int = 4) -> Iterator[tuple[str, str]]:
    """(name, text) mutations of an XML document: each kind of attribute deleted, given values of the wrong
    type or misspelt; elements misspelt; element text replaced; the document truncated or replaced."""
    def rng(what: str) -> random.Random:
        return random.Random(f"{SEED}:{stem}:{what}")

    attributes = [m for m in re.finditer(r'\s([\w:]+)="([^"]*)"', text) if not m.group(1).startswith("xmlns")]
    for m in _by_name(attributes, 1, rng("delete_attribute")):
        yield f"{stem}/delete_attribute:{m.group(1)}@{_line_of(text, m.start())}", text[: m.start()] + text[m.end():]
    r = rng("attribute_value")
    for m in _by_name(attributes, 1, r):
        for value in r.sample(["abc", "-1", "", "1e999", "nan", "0", "soon", "lots", "2.5"], 2):
            yield (f"{stem}/attribute_value:{m.group(1)}={value!r}@{_line_of(text, m.start())}",
                   text[: m.start(2)] + value + text[m.end(2):])
    r = rng("misspell_attribute_value")
    for m in _by_name([m for m in attributes if len(m.group(2)) > 1], 1, r):
        yield (f"{stem}/misspell_value:{m.group(1)}@{_line_of(text, m.start())}",
               text[: m.start(2)] + _typo(m.group(2), r) + text[m.end(2):])
    r = rng("misspell_element")
    for m in _by_name(list(re.finditer(r"<([\w:]+)", text)), 1, r):
        yield (f"{stem}/misspell_element:{m.group(1)}@{_line_of(text, m.start())}",
               text[: m.start(1)] + _typo(m.group(1), r) + text[m.end(1):])
    r = rng("element_text")
    for m in _by_name(list(re.finditer(r"<([\w:]+)>([^<]*\S[^<]*)</", text)), 1, r):
        value = r.choice(["abc", "-1", "", "1e999", "nan", "0"])
        yield (f"{stem}/element_text:{m.group(1)}={value!r}@{_line_of(text, m.start())}",
               text[: m.start(2)] + value + text[m.end(2):])
    for frac in (0.3, 0.8):
        yield f"{stem}/truncate@{frac}", text[: int(len(text) * frac)]
    yield f"{stem}/not_xml", "this is not XML\n"


def ssp_mutants(archive: bytes, per_mutator: int = 4) -> Iterator[Mutant]:
    """Mutations of an SSP archive: entries dropped or corrupted, the system structure broken."""
    rng = random.Random(f"{SEED}:ssp")
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}

    def rebuilt(changes: dict[str, bytes | None]) -> bytes:
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in entries.items():
                new = changes.get(name, data)
                if new is not None:
                    z.writestr(name, new)
        return out.getvalue()

    for name in entries:
        yield Mutant(f"ssp/drop:{name}", rebuilt({name: None}))
    for name in [n for n in entries if n.endswith(".fmu")]:
        yield Mutant(f"ssp/garbage_fmu:{name}", rebuilt({name: b"PK\x03\x04 not really a zip"}))
        yield Mutant(f"ssp/truncated_fmu:{name}", rebuilt({name: entries[name][: len(entries[name]) // 2]}))
    for frac in (0.2, 0.6, 0.99):
        yield Mutant(f"ssp/truncate@{frac}", archive[: int(len(archive) * frac)])
    yield Mutant("ssp/empty", b"")
    yield Mutant("ssp/not_a_zip", b"SystemStructure.ssd\n")
    data = bytearray(archive)
    for _ in range(8):
        data[rng.randrange(len(data))] = rng.randrange(256)
    yield Mutant("ssp/corrupt", bytes(data))
    ssd = entries["SystemStructure.ssd"].decode()
    for name, text in xml_mutants("ssp/ssd", ssd, per_mutator):
        yield Mutant(name, rebuilt({"SystemStructure.ssd": text.encode()}))


def main(argv: list[str]) -> int:
    for path in map(Path, argv or []):
        text = path.read_text()
        make: Callable = csv_mutants if path.suffix == ".csv" else toml_mutants
        for mutant in make(path.name, text):
            print(f"{len(mutant.data):8d}  {mutant.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
