"""The README's install command on a clone-like copy of the repository (the files git tracks,
plus new ones not ignored), into a fresh virtual environment made with --system-site-packages;
then the installed package, run from outside the repository, answers a lookup through
frametree.core, a Mirror of a real server a lookup through the C++ engine, and the README's
example runs. Offline: pip is run with --no-index. ccache (CCACHE_BASEDIR = the copy) keeps
the build to well under a minute."""

import os
import re
import shutil
import subprocess
import sys
import textwrap

README_COMMAND = "scripts/install-python"


# Without git (a copied checkout, as scripts/test-fresh makes): everything but these.
EXCLUDED_DIRS = {".git", ".venv", ".cache", "__pycache__"}


def source_files(repo):
    """The files of a clone: those git tracks plus new ones it does not ignore; without git,
    every file but the build trees (build*/), virtual environments and caches."""
    if shutil.which("git") is not None and os.path.exists(os.path.join(repo, ".git")):
        out = subprocess.run(["git", "-C", repo, "ls-files", "-z", "--cached", "--others",
                              "--exclude-standard"], check=True, capture_output=True).stdout
        return [f for f in out.decode().split("\0") if f]
    files = []
    for top, dirs, names in os.walk(repo):
        rel_top = os.path.relpath(top, repo)
        dirs[:] = [d for d in dirs if d not in EXCLUDED_DIRS and not d.endswith(".egg-info")
                   and not (rel_top == "." and d.startswith("build"))
                   and not (rel_top == "python" and d == "build")]
        files += [os.path.normpath(os.path.join(rel_top, n)) for n in names if n != ".git"]
    return files


def test_readme_says_the_command(repo_dir):
    with open(os.path.join(repo_dir, "README.md"), encoding="utf-8") as f:
        readme = f.read()
    section = readme[readme.index("\n## Python"):]
    assert README_COMMAND in section


def readme_example(repo_dir):
    """The ```python block of the README's section "Python"."""
    with open(os.path.join(repo_dir, "README.md"), encoding="utf-8") as f:
        readme = f.read()
    section = readme[readme.index("\n## Python"):]
    section = section[:section.index("\n## ", 1)]
    return section[section.index("```python\n") + 10:section.index("\n```", section.index(
        "```python\n"))]


def test_install_into_a_fresh_venv(repo_dir, build_dir, tmp_path, server, start_server):
    src = tmp_path / "frametree"
    for rel in source_files(repo_dir):
        path = os.path.join(repo_dir, rel)
        if not os.path.isfile(path):
            continue  # deleted in the work tree
        os.makedirs(os.path.dirname(src / rel), exist_ok=True)
        shutil.copy2(path, src / rel)
    assert not (src / "build").exists() and (src / "python" / "setup.py").exists()
    venv = tmp_path / "venv"
    env = dict(os.environ, CCACHE_BASEDIR=str(src), CCACHE_NOHASHDIR="1")
    for key in ("PYTHONPATH", "FRAMETREE_PYTHON_BUILD_DIR", "VIRTUAL_ENV"):
        env.pop(key, None)
    r = subprocess.run(["bash", str(src / README_COMMAND), "--venv", str(venv)], cwd=src,
                       env=env, capture_output=True, text=True, timeout=540)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    assert (venv / "pyvenv.cfg").read_text().find("include-system-site-packages = true") >= 0

    program = textwrap.dedent("""
        import sys
        import frametree
        from frametree import core, Transform
        assert frametree.__file__.startswith(sys.prefix), frametree.__file__
        tree = core.FrameTree()
        tree.commit([core.PutFrame("world"),
                     core.PutFrame("camera", "world", "static",
                                   [Transform.from_rpy(0, 0, 0, (1.0, 2.0, 3.0))])])
        r = tree.lookup("world", "camera")
        print("core", Transform._wrap(r.transform).apply([0.0, 0.0, 1.0]).tolist(), r.revision)
        client = frametree.Client(sys.argv[1])
        w = client.put_static("installed", "", Transform((1, 0, 0, 0), (0.0, 0.0, 7.0)))
        with frametree.Mirror(client) as m:
            m.wait_for_revision(w.revision, 10.0)
            print("mirror", m.lookup("installed", "installed").revision >= w.revision)
    """)
    run_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    r = subprocess.run([str(venv / "bin" / "python"), "-c", program, server.address],
                       cwd=tmp_path, env=run_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^core \[1\.0, 2\.0, 4\.0\] 1$", r.stdout, re.M), r.stdout
    assert "mirror True" in r.stdout

    # The README's example, with the installed package, against a fresh server.
    fresh = start_server()
    example = readme_example(repo_dir).replace("127.0.0.1:50051", fresh.address)
    r = subprocess.run([str(venv / "bin" / "python"), "-c", example], cwd=tmp_path, env=run_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[[1. 1. 0.]]"
