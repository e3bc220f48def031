"""WebShop product loader: peak memory and time on a generated 1 GB items_shuffle.json, vs json.load.

    python -m benchmarks.run_all webshop_loader          # 1 GB file -> benchmarks/results/webshop_loader.json
    python -m benchmarks.run_all webshop_loader --quick  # 50 MB

The file has the real file's shape: ~3.5 KB records (the full file: 5.2 GB, 1.18 M products, ~4.4 KB) with the
bulky fields the loader drops (product_information, small_description_old, reviews counts, image lists),
plus the attributes file for every product and human instructions for some. Each loader runs in a fresh
interpreter; peak memory is that process's maximum resident set size (ru_maxrss), next to the size of an
interpreter that only imported the loader.

* ``stream``     - `load_catalogue` (cleans and trims each record as it is parsed)
* ``raw_list``   - the previous loader's shape: every raw record kept, then cleaned
* ``json_load``  - the original's `json.load` of the whole file, then cleaning
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gendgrl.envs.webshop.catalogue import ATTRIBUTES_FILE, HUMAN_INSTRUCTIONS_FILE, PRODUCTS_FILE
from gendgrl.envs.webshop.generator import generate_records

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("baseline", "stream", "raw_list", "json_load")


def write_big_catalogue(directory: Path, target_bytes: int, seed: int = 0) -> dict:
    """Write the three files, streaming, until items_shuffle.json reaches `target_bytes`."""
    directory.mkdir(parents=True, exist_ok=True)
    base, base_attributes, base_human = generate_records(2_000, seed=seed)
    base = [r for r in base if len(r["asin"]) <= 10 and r["asin"] != "nan"]
    rng = random.Random(seed)
    filler = " ".join(f"word{i}" for i in range(400))
    count, written = 0, 0
    with (
        open(directory / PRODUCTS_FILE, "w", encoding="utf-8") as products,
        open(directory / ATTRIBUTES_FILE, "w", encoding="utf-8") as attributes,
        open(directory / HUMAN_INSTRUCTIONS_FILE, "w", encoding="utf-8") as human,
    ):
        for f, opening in ((products, "["), (attributes, "{"), (human, "{")):
            f.write(opening)
        human_count = 0
        while written < target_bytes:
            template = base[count % len(base)]
            asin = f"B{count:09d}"
            record = dict(template, asin=asin)
            # What the real records carry and the loader drops (~3 KB of the ~4.4 KB).
            info = {f"Field {i}": filler[rng.randrange(1500) :][:60] for i in range(12)}
            record["product_information"] = info
            record["small_description_old"] = filler[: rng.randrange(600, 1200)]
            record["images"] = [f"https://images.example.com/{asin}-{i}.jpg" for i in range(6)]
            record["total_answered_questions"] = rng.randint(0, 50)
            line = ("," if count else "") + json.dumps(record)
            products.write(line)
            written += len(line.encode())
            attributes.write(("," if count else "") + json.dumps(asin) + ":"
                             + json.dumps(base_attributes[template["asin"]]))  # fmt: skip
            entries = base_human.get(template["asin"])
            if entries and count % 10 == 0:
                human.write(("," if human_count else "") + json.dumps(asin) + ":"
                            + json.dumps([dict(e, asin=asin) for e in entries]))  # fmt: skip
                human_count += 1
            count += 1
        for f, closing in ((products, "]"), (attributes, "}"), (human, "}")):
            f.write(closing)
    return {"records": count, "products_bytes": (directory / PRODUCTS_FILE).stat().st_size,
            "human_products": human_count}  # fmt: skip


def _child(method: str, directory: str) -> None:
    """Run one loader in this (fresh) process and print its time and peak memory as JSON."""
    import resource

    from gendgrl.envs.webshop.catalogue import (
        clean_product,
        is_valid_asin,
        iter_json_array,
        iter_json_object,
        load_catalogue,
    )

    directory = Path(directory)
    start = time.perf_counter()
    products = 0
    if method == "stream":
        products = len(load_catalogue(directory))
    elif method in ("raw_list", "json_load"):
        if method == "json_load":
            with open(directory / PRODUCTS_FILE) as f:
                raw = json.load(f)
        else:
            raw = list(iter_json_array(directory / PRODUCTS_FILE))
        seen, kept = set(), []
        for r in raw:
            if is_valid_asin(r["asin"]) and r["asin"] not in seen:
                seen.add(r["asin"])
                kept.append(r)
        attributes = {k: v for k, v in iter_json_object(directory / ATTRIBUTES_FILE) if k in seen}
        human = {k: v for k, v in iter_json_object(directory / HUMAN_INSTRUCTIONS_FILE) if k in seen}
        cleaned = [clean_product(r, attributes.get(r["asin"]), human.get(r["asin"])) for r in kept]
        products = len(cleaned)
    seconds = time.perf_counter() - start
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(json.dumps({"method": method, "seconds": seconds, "peak_mb": peak_kb / 1024, "products": products}))


def _run(method: str, directory: Path) -> dict:
    code = (f"import sys; sys.path.insert(0, {str(ROOT)!r}); from benchmarks.bench_webshop_loader "
            f"import _child; _child({method!r}, {str(directory)!r})")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise RuntimeError(f"loader {method} failed: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(quick: bool = False, methods=METHODS) -> dict:
    target = 50 * 2**20 if quick else 2**30
    with tempfile.TemporaryDirectory(prefix="webshop-loader-") as tmp:
        t = time.perf_counter()
        files = write_big_catalogue(Path(tmp), target)
        files["write_s"] = time.perf_counter() - t
        runs = {method: _run(method, Path(tmp)) for method in methods}
    base = runs["baseline"]["peak_mb"]
    print(f"WebShop loader on a generated {files['products_bytes'] / 2**20:.0f} MiB items_shuffle.json "
          f"({files['records']} records; interpreter alone {base:.0f} MiB)")  # fmt: skip
    print(f"  {'method':>10} {'seconds':>8} {'peak MiB':>9} {'above interp.':>13} {'products':>9}")
    for method, r in runs.items():
        if method != "baseline":
            print(f"  {method:>10} {r['seconds']:>8.1f} {r['peak_mb']:>9.0f} {r['peak_mb'] - base:>13.0f} "
                  f"{r['products']:>9}")  # fmt: skip
    ratio = (runs["json_load"]["peak_mb"] - base) / max(runs["stream"]["peak_mb"] - base, 1e-9)
    print(f"  json.load needs {ratio:.1f}x the streaming loader's memory (above the interpreter)")
    return {"file": files, "runs": runs, "json_load_over_stream_memory": ratio}


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
