"""Write ``dreamplan/language/common_words.txt``: common English words, never typo-corrected.

    pip install wordfreq && python tools/common_words.py

A word a person typed that is itself a common English word is not a typo of a word
the parser knows: "book" is not "blok" (block), "fellow" is not "yellow", "read" is
not "red", "know" is not "now". The parser's typo correction
(:func:`dreamplan.language.tokens.tokenize`) leaves these words as they are
(unknown, unless the lexicon knows them). The list: every lower-case ASCII word of
``wordfreq``'s English list with a Zipf frequency of at least :data:`MIN_ZIPF`
(about once in 10,000 words of text or more often). Development only: dreamplan
reads the written file and needs no wordfreq.
"""

from __future__ import annotations

from pathlib import Path

MIN_ZIPF = 4.0
OUT = Path(__file__).resolve().parents[1] / "dreamplan" / "language" / "common_words.txt"


def main() -> None:
    from wordfreq import top_n_list, zipf_frequency

    words = sorted(
        {
            w
            for w in top_n_list("en", 60000)
            if w.isascii() and w.isalpha() and w == w.lower() and zipf_frequency(w, "en") >= MIN_ZIPF
        }
    )
    OUT.write_text(
        f"# common English words (wordfreq Zipf >= {MIN_ZIPF}), written by tools/common_words.py\n"
        + "\n".join(words)
        + "\n"
    )
    print(f"{len(words)} words -> {OUT}")


if __name__ == "__main__":
    main()
