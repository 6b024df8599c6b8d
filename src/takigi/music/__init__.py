"""The hayashi: score files (takigi.music.score), the default score (takigi.music.default)
and offline audio rendering through the viewer's Web Audio synthesis (takigi.music.render).
See docs/music.md and docs/formats/score.md."""
