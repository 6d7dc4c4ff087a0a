"""pst.provenance: the commit a training and a run record, from a checkout, a git archive or
an installed wheel."""

from __future__ import annotations

import os

import pytest
from pst import provenance


def test_a_run_from_a_git_archive_records_the_archived_commit(tmp_path, monkeypatch):
    import io
    import subprocess
    import tarfile
    from pathlib import Path

    import pst._archive_commit
    import pst._native

    repo = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    archive = subprocess.run(
        ["git", "-C", str(repo), "archive", "HEAD", "python/pst/_archive_commit.py"], capture_output=True, check=True
    ).stdout
    text = tarfile.open(fileobj=io.BytesIO(archive)).extractfile("python/pst/_archive_commit.py").read().decode()
    namespace: dict = {}
    exec(text, namespace)
    assert namespace["COMMIT"] == head.stdout.strip()  # .gitattributes' export-subst wrote it

    # Outside a checkout (git fails), git_commit reports the archive's commit, else unknown.
    def no_git(*args, **kwargs):
        raise subprocess.CalledProcessError(128, args[0])

    monkeypatch.setattr(subprocess, "run", no_git)
    monkeypatch.setattr(pst._archive_commit, "COMMIT", namespace["COMMIT"])
    assert provenance.git_commit() == f"{head.stdout.strip()} (archive)"
    monkeypatch.setattr(pst._archive_commit, "COMMIT", "$Format:%H$")
    monkeypatch.setattr(pst._native, "__build_commit__", "unknown")
    assert provenance.git_commit() == "unknown"


def test_an_installed_wheel_records_the_commit_its_extension_was_built_from(monkeypatch):
    """No checkout and no archive at run time (a wheel in site-packages): the commit build.rs
    wrote into the extension, which is this checkout's HEAD when the extension was built here."""
    import subprocess
    from pathlib import Path

    import pst._archive_commit
    import pst._native

    repo = Path(__file__).resolve().parents[1]
    built = pst._native.__build_commit__
    if built == "unknown":
        pytest.skip("the extension was built without git (from an sdist or a tree outside a checkout)")
    commit = built.removesuffix("+dirty")
    assert len(commit) == 40 and all(c in "0123456789abcdef" for c in commit), built
    # A commit object of this repository (an amend or a rebase since the build keeps it).
    subprocess.run(["git", "-C", str(repo), "cat-file", "-e", f"{commit}^{{commit}}"], check=True)

    def no_git(*args, **kwargs):
        raise subprocess.CalledProcessError(128, args[0])

    monkeypatch.setattr(subprocess, "run", no_git)
    monkeypatch.setattr(pst._archive_commit, "COMMIT", "$Format:%H$")
    assert provenance.git_commit() == f"{built} (built)"


def test_an_install_inside_another_git_repository_does_not_record_its_commit(tmp_path, monkeypatch):
    """pyenv keeps site-packages inside its own git checkout: pst installed there is no checkout
    of pst, and must not report pyenv's commit."""
    import shutil
    import subprocess

    import pst._archive_commit
    import pst._native

    outer = tmp_path / "prefix"
    installed = outer / "site-packages" / "pst"
    installed.mkdir(parents=True)
    shutil.copy(provenance.__file__, installed / "provenance.py")
    (outer / "README").write_text("another project")
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    for args in (["init", "-q"], ["add", "README"], ["commit", "-q", "-m", "x"]):
        subprocess.run(["git", "-C", str(outer), *args], check=True, env={**os.environ, **env})
    monkeypatch.setattr(provenance, "__file__", str(installed / "provenance.py"))
    monkeypatch.setattr(pst._archive_commit, "COMMIT", "$Format:%H$")
    monkeypatch.setattr(pst._native, "__build_commit__", "unknown")
    assert provenance.git_commit() == "unknown"
    # The same file tracked by that repository is a checkout: its commit is recorded.
    subprocess.run(["git", "-C", str(outer), "add", "site-packages"], check=True)
    subprocess.run(["git", "-C", str(outer), "commit", "-q", "-m", "y"], check=True, env={**os.environ, **env})
    head = subprocess.run(["git", "-C", str(outer), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    assert provenance.git_commit() == head.stdout.strip()
