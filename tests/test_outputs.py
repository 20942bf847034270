"""A user's files are never at risk: every command that writes replaces only what ykgen wrote
itself, never lets its target disappear, whatever fails or interrupts it, cleans up after
itself and honours the umask."""
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ykgen.design import assembly as D
from ykgen.codegen import emit
from ykgen import outputs
from ykgen.cli import main
from ykgen.errors import YkgenError

YK = [sys.executable, "-m", "ykgen.cli"]


def snapshot(root):
    """Every path under root with its type and content hash (what must not change)."""
    root = Path(root)
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def firmware_tree(d):
    (d / "src").mkdir(parents=True)
    (d / "src" / "main.c").write_text("int main(void) { return 0; }\n")
    (d / "Makefile").write_text("all:\n\tcc src/main.c\n")
    (d / ".git").mkdir()
    (d / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (d / "notes.txt").write_text("my notes\n")
    return d


def run(args, cwd=None, **kw):
    return subprocess.run(YK + [str(a) for a in args], capture_output=True, text=True, cwd=cwd, **kw)


def one_line_error(p, *frags):
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    for f in frags:
        assert f in p.stderr, p.stderr


@pytest.fixture(scope="module")
def strut_design():
    return D.load_design("strut")


def test_generate_refuses_a_directory_of_the_users_files(tmp_path, capsys):
    fw = firmware_tree(tmp_path / "fw")
    before = snapshot(fw)
    assert main(["generate", "strut", "-o", str(fw)]) == 2
    err = capsys.readouterr().err
    assert "holds files ykgen did not write" in err and "notes.txt" in err
    assert snapshot(fw) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fw"]


@pytest.mark.parametrize("target", [".", "..", "/", "CWD", "ANCESTOR"])
def test_generate_refuses_the_working_directory_its_ancestors_and_root(tmp_path, target):
    w = tmp_path / "w"
    cwd = firmware_tree(w / "a" / "b")
    o = {"CWD": str(cwd), "ANCESTOR": "../../../w"}.get(target, target)
    before, root_before = snapshot(tmp_path), sorted(os.listdir("/"))
    p = run(["generate", "strut", "-o", o], cwd=cwd)
    one_line_error(p, "give a new directory")
    assert snapshot(tmp_path) == before
    assert sorted(os.listdir("/")) == root_before


def test_regenerate_replaces_only_an_unchanged_earlier_output(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["generate", "strut", "-o", str(out)]) == 0
    first = snapshot(out)
    assert outputs.MANIFEST in first
    assert main(["generate", "strut", "-o", str(out)]) == 0  # an unchanged earlier output
    assert snapshot(out) == first
    (out / "notes.txt").write_text("mine\n")
    assert main(["generate", "strut", "-o", str(out)]) == 2
    assert "did not write (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine\n"
    (out / "notes.txt").unlink()
    with open(out / "strut.c", "a") as f:
        f.write("/* my edit */\n")
    edited = snapshot(out)
    assert main(["generate", "strut", "-o", str(out)]) == 2
    assert "changed since ykgen wrote it: strut.c" in capsys.readouterr().err
    assert snapshot(out) == edited


def test_an_empty_directory_keeps_its_permissions(tmp_path):
    out = tmp_path / "gen"
    out.mkdir()
    os.chmod(out, 0o751)
    assert main(["generate", "strut", "-o", str(out)]) == 0
    assert (out.stat().st_mode & 0o777) == 0o751


def test_a_symbolic_link_is_followed_and_kept(tmp_path):
    real = tmp_path / "real"
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    real.mkdir()
    assert main(["generate", "strut", "-o", str(link)]) == 0
    assert link.is_symlink() and (real / "strut.h").is_file()


def test_generated_files_follow_the_umask(tmp_path):
    p = subprocess.run(["sh", "-c", f"umask 027 && {sys.executable} -m ykgen.cli generate strut -o {tmp_path / 'g'}"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "g").stat().st_mode & 0o777 == 0o750
    for f in (tmp_path / "g").iterdir():
        assert f.stat().st_mode & 0o777 == 0o640, f
    outputs_json = tmp_path / "v.json"
    p = subprocess.run(["sh", "-c", f"umask 077 && {sys.executable} -c \"from ykgen.cli import _write_json; "
                        f"_write_json('{outputs_json}', 'verify', {{}})\""], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert outputs_json.stat().st_mode & 0o777 == 0o600


class Boom(Exception):
    pass


def _fail(*a, **k):
    raise Boom()


@pytest.mark.parametrize("where", ["exchange", "between_renames", "writing", "interrupt_writing"])
def test_a_fault_at_any_step_leaves_the_old_output_whole(tmp_path, strut_design, monkeypatch, where):
    out = tmp_path / "gen"
    emit.generate(strut_design, out)
    before = snapshot(out)
    if where == "exchange":
        monkeypatch.setattr(outputs, "_exchange", _fail)
    elif where == "between_renames":
        # the fallback of two renames where the kernel cannot exchange, failing between them
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
        monkeypatch.setattr(outputs, "_between_renames", _fail)
    else:
        calls = []
        real_write = Path.write_text

        def write(self, *a, **k):
            calls.append(self)
            if len(calls) == 3:
                raise KeyboardInterrupt() if where == "interrupt_writing" else Boom()
            return real_write(self, *a, **k)
        monkeypatch.setattr(Path, "write_text", write)
    with pytest.raises((Boom, KeyboardInterrupt)):
        emit.generate(D.load_design("strut", {"adaptation.forgetting": 0.98}), out)
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"], "a temporary directory was left behind"


def test_the_fallback_swap_replaces_the_output(tmp_path, strut_design, monkeypatch):
    out = tmp_path / "gen"
    emit.generate(strut_design, out)
    monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    emit.generate(D.load_design("strut", {"adaptation.forgetting": 0.98}), out)
    assert '"forgetting": 0.98' in (out / "strut.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]


def test_sigterm_during_report_leaves_no_partial_output(tmp_path):
    """The report takes seconds: SIGTERM while it is being written removes its temporary
    directory; an earlier report stays whole."""
    out = tmp_path / "rep"
    for earlier in (False, True):
        if earlier:
            out.mkdir()
            (out / outputs.MANIFEST).write_text(json.dumps({"kind": "report", "files": {}}))
        before = snapshot(tmp_path)
        proc = subprocess.Popen(YK + ["report", "strut", "-o", str(out), "--segment-seconds", "0.5", "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 120
        while time.time() < deadline and not any(p.name.startswith(".rep.ykgen-") for p in tmp_path.iterdir()):
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)   # inside the writing, which takes longer than this even on a quiet machine
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 143, err
        assert snapshot(tmp_path) == before, "a partial report or its temporary directory was left"


def test_report_keeps_a_file_the_user_put_beside_an_earlier_report(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / outputs.MANIFEST).write_text(json.dumps({"kind": "report", "files": {}}))
    (out / "my-notes.md").write_text("keep me\n")
    assert main(["report", "strut", "-o", str(out), "--segment-seconds", "0.2", "--quiet"]) == 2
    assert "did not write (my-notes.md)" in capsys.readouterr().err
    assert (out / "my-notes.md").read_text() == "keep me\n"


def test_an_output_of_another_command_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / outputs.MANIFEST).write_text(json.dumps({"kind": "report", "files": {}}))
    assert main(["generate", "strut", "-o", str(out)]) == 2
    assert "holds the output of 'ykgen report'" in capsys.readouterr().err


SHORT = "\n[scenarios.q]\nsegments = [[35.0]]\nduration_s = 0.2\n"  # a 0.2 s scenario: quick runs


@pytest.mark.parametrize("cmd", [["simulate", "--scenario", "q"], ["verify", "--scenario", "q", "--random", "0"]])
def test_json_never_overwrites_a_file_ykgen_did_not_write(tmp_path, capsys, cmd):
    design = tmp_path / "s.toml"
    design.write_text(D.example_text("strut") + SHORT)
    before = design.read_bytes()
    assert main([cmd[0], str(design), *cmd[1:], "--json", str(design)]) == 2
    assert "is not the JSON report of an earlier" in capsys.readouterr().err
    assert design.read_bytes() == before
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"ykgen": "0.1.0", "output": "pil"}))
    assert main([cmd[0], str(design), *cmd[1:], "--json", str(other)]) == 2
    capsys.readouterr()
    mine = tmp_path / "m.json"
    for _ in range(2):  # new, then its own earlier output: both written
        assert main([cmd[0], str(design), *cmd[1:], "--json", str(mine)]) == 0
        assert json.loads(mine.read_text())["output"] == cmd[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "other.json", "s.toml"]


def test_verify_leaves_nothing_in_the_temporary_folder(tmp_path):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    gen = tmp_path / "gen"
    design = tmp_path / "s.toml"
    design.write_text(D.example_text("strut") + SHORT)
    assert run(["generate", design, "-o", gen]).returncode == 0
    for extra in ([], ["--against", gen]):
        p = run(["verify", design, "--scenario", "q", "--random", "1", "--random-samples", "200", *extra],
                env={**os.environ, "TMPDIR": str(tmpdir)})
        assert p.returncode == 0, p.stderr
        assert list(tmpdir.iterdir()) == []


def test_check_dir_unit_cases(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(YkgenError, match="not a directory"):
        outputs.check_dir(f, "generate", "the generated code")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / outputs.MANIFEST).write_text("{not json")
    with pytest.raises(YkgenError, match="unreadable"):
        outputs.check_dir(bad, "generate", "the generated code")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    with pytest.raises(YkgenError, match="dangling"):
        outputs.check_dir(dangling, "generate", "the generated code")
