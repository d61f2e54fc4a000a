"""Dataset generation: identical files for any number of workers, caching, atomic reruns."""

from __future__ import annotations

import json

import pytest

import terrainest.datasets as ds
from terrainest.datasets import DatasetConfig, cache_dir, cached_dataset, generate_dataset, load_dataset


def small(**kw):
    base = dict(rig="whisker", terrains=("floor", "sand"), seconds=2.0, seeds=(0, 1), speeds=(0.2,))
    base.update(kw)
    return DatasetConfig(**base)


def files_of(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.npz"))}


def test_workers_give_byte_identical_files(tmp_path):
    one = generate_dataset(small(), tmp_path / "one", workers=1)
    two = generate_dataset(small(), tmp_path / "two", workers=2)
    a, b = files_of(one), files_of(two)
    assert len(a) == 4 and a == b
    assert (one / "manifest.json").read_text() == (two / "manifest.json").read_text()
    data = load_dataset(one)
    assert sorted(data) == ["floor", "sand"] and len(data["floor"]) == 2
    rec = data["sand"][1]
    assert rec.channels == ("hall_bottom", "hall_middle", "hall_top")
    assert rec.meta["dataset_job"]["seed"] == 1 and set(rec.labels) == {"sand"}


def test_rerun_reuses_and_interrupted_run_completes(tmp_path, monkeypatch):
    folder = generate_dataset(small(), tmp_path / "d")
    before = files_of(folder)
    calls = []
    real = ds.run_job

    def counting(job, out_dir):
        calls.append(job["file"])
        return real(job, out_dir)

    monkeypatch.setattr(ds, "run_job", counting)
    generate_dataset(small(), folder)
    assert calls == []  # complete: nothing simulated
    # an interrupted run: the manifest and one file missing
    (folder / "manifest.json").unlink()
    victim = sorted(before)[1]
    (folder / victim).unlink()
    generate_dataset(small(), folder)
    assert calls == [victim]
    assert files_of(folder) == before


def test_other_configuration_in_folder_is_refused(tmp_path):
    folder = generate_dataset(small(), tmp_path / "d")
    with pytest.raises(ValueError, match="another configuration"):
        generate_dataset(small(seconds=3.0), folder)


def test_tampered_file_is_detected(tmp_path):
    folder = generate_dataset(small(seeds=(0,)), tmp_path / "d")
    target = next(folder.glob("floor*.npz"))
    data = bytearray(target.read_bytes())
    data[-200] ^= 0xFF
    target.write_bytes(bytes(data))
    with pytest.raises(ValueError):
        load_dataset(folder)
    with pytest.raises(ValueError, match="not a terrainest dataset"):
        load_dataset(tmp_path)


def test_digest_depends_on_configuration_and_terrains():
    a, b = small(), small(seconds=3.0)
    assert a.digest() != b.digest()
    assert a.digest() == small().digest()
    assert len({j["job_seed"] for j in a.jobs()}) == len(a.jobs())


@pytest.mark.parametrize("kwargs, match", [
    (dict(rig="tank"), "unknown rig"), (dict(terrains=()), "at least one"),
    (dict(terrains=("mud",)), "unknown terrain"), (dict(seconds=0.0), "seconds"),
    (dict(seeds=(-1,)), "seeds"), (dict(speeds=(0.0,)), "speeds"),
    (dict(rig="leg", speeds=(0.2,)), "whisker rig only"), (dict(terrains=("floor", "floor")), "repeat"),
])
def test_config_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small(**kwargs)


def test_cache_location(tmp_path, monkeypatch):
    monkeypatch.setenv("TERRAINEST_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    folder = cached_dataset(small(seeds=(0,), seconds=1.0))
    assert folder.parent == tmp_path / "c" / "datasets"
    again = cached_dataset(small(seeds=(0,), seconds=1.0))
    assert again == folder
    monkeypatch.delenv("TERRAINEST_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "terrainest"


def test_dask_local_cluster_gives_identical_files(tmp_path):
    pytest.importorskip("distributed")
    one = generate_dataset(small(seeds=(0,)), tmp_path / "one", workers=1)
    dask = generate_dataset(small(seeds=(0,)), tmp_path / "dask", scheduler="local")
    assert files_of(one) == files_of(dask)
    manifest = json.loads((dask / "manifest.json").read_text())
    assert len(manifest["files"]) == 2
