"""A file changed since an input was read from it, told by its stat where the stat can tell and by
its content where it cannot (dtviewer.app.stamps): real files rewritten in place."""

from __future__ import annotations

import os
import shutil

from dtviewer.app import stamps
from dtviewer.app.stamps import FileStamp, changed, stamp_after, stamp_before


def _old_signature(path):
    """The (size, mtime, inode) the viewer judged a file by before."""
    st = os.stat(path)
    return (st.st_size, st.st_mtime_ns, st.st_ino)


def test_a_same_size_rewrite_with_its_mtime_put_back_is_a_change(tmp_path):
    f = tmp_path / "tgt.obj"
    f.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    stamp = FileStamp.before(f).after()
    before, st = _old_signature(f), os.stat(f)
    with open(f, "r+b") as fh:                  # rewritten in place: same inode, same size
        fh.write(b"v 0 0 5")
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert _old_signature(f) == before          # size, mtime and inode could not tell
    assert changed(stamp)


def test_a_copy_over_the_file_is_a_change_and_the_same_bytes_are_not(tmp_path):
    f, other = tmp_path / "markers.json", tmp_path / "other.json"
    f.write_text('{"a": 1}')
    other.write_text('{"a": 2}')
    stamp = FileStamp.before(f).after()
    assert not changed(stamp)
    shutil.copyfile(f, tmp_path / "same.json")
    os.replace(tmp_path / "same.json", f)        # a copy of itself renamed over it: another inode, same bytes
    assert not changed(stamp)
    f.write_text('{"a": 1}')                     # rewritten with the same bytes
    assert not changed(stamp)
    shutil.copyfile(other, f)                    # a copy of another file of the same size over it
    assert changed(stamp)
    f.unlink()
    assert changed(stamp)


def test_a_rewrite_in_the_same_second_on_a_coarse_clock_is_told_by_the_content(tmp_path, monkeypatch):
    """A file system whose timestamps have whole seconds: a same-size rewrite within the second of
    the read leaves every figure of the stat as it was; the content decides."""
    real = stamps._stat

    def coarse(path):
        st = real(path)
        if st is None:
            return None
        size, mtime, ctime, ino, dev = st
        return (size, mtime // 10**9 * 10**9, ctime // 10**9 * 10**9, ino, dev)

    monkeypatch.setattr(stamps, "_stat", coarse)
    f = tmp_path / "poses.npz"
    f.write_bytes(b"A" * 4096)
    for _ in range(100):                         # within one second of the clock, as a fast script does
        stamp = FileStamp.before(f).after()
        with open(f, "r+b") as fh:
            fh.write(b"B")
        if coarse(f) == stamp.stat:
            break
        f.write_bytes(b"A" * 4096)
    assert coarse(f) == stamp.stat               # the stat cannot tell
    assert changed(stamp)
    f.write_bytes(b"A" * 4096)                   # back to the bytes read
    assert not changed(stamp)


def test_a_file_changed_while_it_was_read_never_compares_equal(tmp_path):
    f = tmp_path / "src.obj"
    f.write_text("v 0 0 0\n")
    begun = stamp_before(f)
    f.write_text("v 1 1 1 1\n")                  # meanwhile: what was read is not what is there
    stamp = stamp_after(begun)
    assert stamp.files[0].digest is None and changed(stamp.files[0])
    assert stamp.changed_files() == [str(f)]


def test_a_folder_of_poses_that_gains_a_file_has_changed(tmp_path):
    for k in range(2):
        (tmp_path / f"walk-{k}.obj").write_text(f"v {k} 0 0\n")
    stamp = stamp_after(stamp_before("poses", [str(tmp_path)]))
    assert stamp.changed_files() == []
    (tmp_path / "walk-2.obj").write_text("v 2 0 0\n")
    assert stamp.changed_files() == [str(tmp_path / "walk-2.obj")]
