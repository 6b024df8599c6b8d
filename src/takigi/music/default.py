"""The default score: the hayashi the default kata is timed to (docs/music.md, "The default score").

Its length is the default performance's (takigi.motion.kata.default_kata().duration): the tempo
map's bpm values are scaled so that the score ends when the kata does. The tempo rises
through the piece (jo-ha-kyu: the-noh.com, "Johakyū"; the kata's step times shorten the same
way, takigi.motion.kata): five sections at relative tempi 1 : 1.15 : 1.3 : 1.45 : 1.75.

The patterns are authored for takigi in the idiom of the hayashi, not transcribed from a named
piece (no public machine-readable Noh drum score exists that we could use):
- the eight-beat bar (yatsu-byoshi) and strokes on beats and half-beats (Tamba Akira, "The
  Musical Structure of Noh", 1981);
- the kotsuzumi's soft "pon" (open, resonant) and hard "ta" (high, dry), the otsuzumi's dry
  "kan", the taiko's stick strokes, each stroke prepared by a drummer's call (kakegoe "yo" /
  "ho", "iya" in the faster sections) on the half-beat before it (Tamba, ibid.);
- the kotsuzumi's steady "po, po, po" under a faster otsuzumi in the quick close
  (the-noh.com, "Hayatsuzumi", db2.the-noh.com/edic/2011/07/hayatuzumi.html);
- the nohkan's high piercing hishigi opening the piece and marking section changes
  (culturesofjapan.com/noh-flute: "the hishigi is used to produce a higher, more piercing
  sound"), melodic phrases of four beats otherwise;
- the taiko joins only in the ha and kyu (it plays for only a portion of a Noh: JPARC,
  "Musicians", jparc.online/nohgaku_top/performance-nohgaku/performers/musicians/);
- the chorus (jiutai) sings a bar-long phrase in CHORUS_BARS: in the soft mode (yowagin) through
  the jo and ha, in the strong mode (tsuyogin) through the kyu (the two modes of utai: Tamba,
  ibid.); where it sings is an authored choice, not a piece's.
"""

from __future__ import annotations

from takigi.music.score import BEATS_PER_BAR, FORMAT, VERSION, validate

BARS = 16
CHORUS_BARS = (2, 3, 5, 8, 11, 13, 14, 15)
SECTIONS = ((0, 1.0, "jo"), (4, 1.15, "ha (jo)"), (7, 1.3, "ha (ha)"), (10, 1.45, "ha (kyu)"), (13, 1.75, "kyu"))
SOURCES = {
    "tamba": "Tamba Akira, The Musical Structure of Noh, tr. Patricia Matoré, Tokai University Press, 1981: "
             "the eight-beat bar (yatsu-byoshi), kakegoe preparing strokes, the chant's yowagin and tsuyogin",
    "the-noh-johakyu": "the-noh.com, 'Johakyū' (slow jo, tempo gaining in ha, fastest kyū)",
    "the-noh-hayatsuzumi": "db2.the-noh.com/edic/2011/07/hayatuzumi.html (kotsuzumi 'po, po, po' under the otsuzumi)",
    "culturesofjapan-nohkan": "culturesofjapan.com/noh-flute (hishigi: the higher, piercing nohkan sound)",
    "jparc-musicians": "jparc.online/nohgaku_top/performance-nohgaku/performers/musicians/ "
                       "(the four instruments; the taiko plays only a portion)",
}


def _bar_events(bar: int, section: int) -> list[dict]:
    ev = []

    def add(inst, stroke, beat, **kw):
        ev.append({"instrument": inst, "stroke": stroke, "bar": bar, "beat": beat, **kw})

    if section == 0:                              # jo: sparse, kan / pon, calls between
        add("otsuzumi", "kan", 1.0)
        add("kakegoe", "ho", 2.5)
        add("kotsuzumi", "pon", 3.0)
        add("kakegoe", "yo", 4.5)
        add("otsuzumi", "kan", 5.0)
        add("kotsuzumi", "ta", 7.0, velocity=0.8)
        add("kotsuzumi", "pon", 8.0)
    elif section in (1, 2, 3):                    # ha: denser, the taiko enters
        add("otsuzumi", "kan", 1.0)
        add("kotsuzumi", "pon", 2.0)
        add("kakegoe", "yo", 2.5)
        add("kotsuzumi", "ta", 3.0)
        add("otsuzumi", "kan", 4.0, velocity=0.8)
        add("kotsuzumi", "pon", 5.0)
        add("kakegoe", "ho", 6.5)
        add("otsuzumi", "kan", 7.0)
        add("kotsuzumi", "pon", 8.0)
        if section >= 2:
            for b in (2.5, 4.5, 6.0, 8.5):
                add("taiko", "ten" if b in (6.0,) else "tsuku", b, velocity=0.7)
    else:                                         # kyu: fast, kotsuzumi pon on every beat, kan off-beat
        for b in range(1, 9):
            add("kotsuzumi", "pon" if b % 2 else "ta", float(b), velocity=0.9)
            add("taiko", "ten", b + 0.5, velocity=0.8)
        add("otsuzumi", "kan", 1.5)
        add("otsuzumi", "kan", 5.5)
        add("kakegoe", "iya", 4.5)
        add("kakegoe", "yo", 8.5)
    if bar in CHORUS_BARS:                        # the chorus: the whole bar, strong in the kyu
        add("jiutai", "tsuyogin" if section == 4 else "yowagin", 1.0, duration_beats=8.0, velocity=0.9)
    # the nohkan: a four-beat phrase every bar on beats 1-4 / 5-8 alternately, the hishigi at
    # the first bar of each section
    starts = [s[0] for s in SECTIONS]
    if bar in starts:
        add("nohkan", "hishigi", 1.0, duration_beats=1.0)
        add("nohkan", "phrase", 2.0, duration_beats=3.0)
    else:
        add("nohkan", "phrase", 1.0 if bar % 2 else 5.0, duration_beats=4.0)
    return ev


def default_score(duration_s: float | None = None) -> dict:
    """The default score, its length `duration_s` (default: the default kata's)."""
    if duration_s is None:
        from takigi.motion.kata import default_kata
        duration_s = default_kata().duration
    bounds = [s[0] for s in SECTIONS] + [BARS]
    beats_at_unit = sum((bounds[i + 1] - bounds[i]) * BEATS_PER_BAR / SECTIONS[i][1] for i in range(len(SECTIONS)))
    base = 60.0 * beats_at_unit / float(duration_s)      # sum(beats / (base * r)) * 60 = duration
    section_of = {}
    for i, (b0, _, _) in enumerate(SECTIONS):
        for b in range(b0, bounds[i + 1]):
            section_of[b] = i
    events = [e for bar in range(BARS) for e in _bar_events(bar, section_of[bar])]
    score = {
        "format": FORMAT, "version": VERSION,
        "title": "takigi default hayashi (authored; timed to the default kata)",
        "sources": SOURCES,
        "bars": BARS,
        "grid": {"beats_per_bar": BEATS_PER_BAR, "subdivision": 2},
        "tempo": [{"bar": b0, "bpm": base * r, "section": name} for b0, r, name in SECTIONS],
        "events": events,
    }
    return validate(score)
