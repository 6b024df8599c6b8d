"""Score files (takigi.music.score, docs/formats/score.md): the validator refuses bad scores
naming the event; the default score lasts exactly the default kata and its tempo rises."""

from __future__ import annotations

import copy
import json

import pytest

from takigi.errors import InputError
from takigi.music import score as S
from takigi.music.default import default_score


@pytest.fixture(scope="module")
def default():
    return default_score()


def test_default_score_lasts_the_default_kata(default):
    from takigi.motion.kata import default_kata
    assert abs(S.duration_s(default) - default_kata().duration) < 1e-9


def test_default_tempo_rises_jo_ha_kyu(default):
    bpm = [t["bpm"] for t in default["tempo"]]
    assert all(b1 > b0 for b0, b1 in zip(bpm, bpm[1:])), bpm
    assert {e["instrument"] for e in default["events"]} == set(S.INSTRUMENTS)
    assert any(e["stroke"] == "hishigi" for e in default["events"])


def test_beat_time_is_the_sum_of_beat_lengths():
    sc = {"tempo": [{"bar": 0, "bpm": 60.0}, {"bar": 1, "bpm": 120.0}], "bars": 2}
    assert S.beat_time(sc, 0) == 0
    assert S.beat_time(sc, 8) == pytest.approx(8.0)           # 8 beats at 1 s
    assert S.beat_time(sc, 12) == pytest.approx(10.0)         # + 4 beats at 0.5 s
    assert S.duration_s(sc) == pytest.approx(12.0)


def test_timed_events_on_grid(default):
    ev = S.timed_events(default)
    assert len(ev) == len(default["events"])
    assert all(e["t"] >= 0 and e["dur"] >= 0 for e in ev)
    assert ev[-1]["t"] < S.duration_s(default)


def _with(default, i, **kw):
    sc = copy.deepcopy(default)
    sc["events"][i].update(kw)
    return sc


@pytest.mark.parametrize("change, entry, words", [
    (dict(instrument="shamisen"), "events[3].instrument", "unknown instrument"),
    (dict(stroke="boom"), "events[3].stroke", "unknown"),
    (dict(beat=2.25), "events[3].beat", "off the grid"),
    (dict(beat=9.0), "events[3].beat", "beat must be in"),
    (dict(bar=99), "events[3].bar", "bar must be"),
    (dict(instrument="nohkan", stroke="phrase", duration_beats=-1.0), "events[3].duration_beats", ">= 0"),
    (dict(duration_beats=2.0), "events[3].duration_beats", "no duration"),
    (dict(velocity=0.0), "events[3].velocity", "(0, 1]"),
    (dict(instrument="jiutai", stroke="yowagin"), "events[3].duration_beats", "needs its length"),
    (dict(instrument="jiutai", stroke="kan", duration_beats=2.0), "events[3].stroke", "unknown jiutai stroke"),
    (dict(instrument="jiutai", stroke="tsuyogin", duration_beats=-2.0), "events[3].duration_beats", ">= 0"),
])
def test_bad_events_are_refused_naming_the_event(default, change, entry, words):
    with pytest.raises(InputError) as ei:
        S.validate(_with(default, 3, **change), path="my_score.json")
    msg = str(ei.value)
    assert entry in msg and words in msg and "my_score.json" in msg


def test_bad_tempo_and_header_refused(default):
    for mut, entry in [(lambda s: s["tempo"].__setitem__(0, {"bar": 1, "bpm": 60}), "tempo[0].bar"),
                       (lambda s: s["tempo"][1].__setitem__("bpm", -5), "tempo[1].bpm"),
                       (lambda s: s.__setitem__("grid", {"beats_per_bar": 4}), "grid.beats_per_bar"),
                       (lambda s: s.__setitem__("format", "midi"), "format")]:
        sc = copy.deepcopy(default)
        mut(sc)
        with pytest.raises(InputError, match=entry.replace("[", r"\[").replace("]", r"\]")):
            S.validate(sc)


def test_load_refuses_unreadable(tmp_path):
    p = tmp_path / "s.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="not a readable JSON score"):
        S.load(p)
    with pytest.raises(InputError, match="no such score file"):
        S.load(tmp_path / "missing.json")


def test_cli_refuses_a_bad_score_before_the_browser(tmp_path, default, capsys):
    from takigi.cli import main
    bundle = tmp_path / "b"
    bundle.mkdir()
    (bundle / "bundle.json").write_text('{"format": "takigi-bundle"}')
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_with(default, 5, instrument="kazoo")))
    assert main(["render", str(bundle), "--audio", str(tmp_path / "o.wav"), "--score", str(bad)]) == 2
    assert "events[5].instrument" in capsys.readouterr().err
    assert not (tmp_path / "o.wav").exists()
