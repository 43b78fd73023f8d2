"""How result tables are written, shared by the leaderboard, the paired comparisons and the seed sections:
one LaTeX escaping, one CSV float format and one Markdown and LaTeX table layout, so every file
regenerates byte for byte the same way."""

from __future__ import annotations

import pandas as pd


def tex(s: str) -> str:
    """Text → LaTeX (booktabs tables): special characters escaped, the tables' symbols as math."""
    return (str(s).replace("\\", "\\textbackslash{}").replace("&", "\\&").replace("%", "\\%").replace("_", "\\_")
            .replace("#", "\\#").replace("↓", "$\\downarrow$").replace("↑", "$\\uparrow$").replace("°", "$^\\circ$")
            .replace("–", "--").replace("—", "---").replace("†", "$\\dagger$").replace("‡", "$\\ddagger$"))


def csv_text(df: pd.DataFrame) -> str:
    """A table as CSV text with a stable float format (6 significant digits, \\n line ends)."""
    return df.to_csv(index=False, float_format="%.6g", lineterminator="\n")


def md_table(head: list[str], lines: list[list[str]]) -> str:
    """A Markdown pipe table (no blank line after it)."""
    return "| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n" + "".join(
        "| " + " | ".join(line) + " |\n" for line in lines)


def tex_table(caption: str, head: list[str], lines: list[list[str]], cols: str, *, size: str = "small",
              fit: bool = False) -> str:
    """A booktabs table float, every cell escaped with :func:`tex`; ``fit`` scales the tabular to the text
    width (a wide table would run off the page)."""
    open_, close = ("\\resizebox{\\linewidth}{!}{%\n", "}") if fit else ("", "")
    return (f"\n\\begin{{table}}[t]\\centering\\{size}\n\\caption{{{tex(caption)}}}\n"
            f"{open_}\\begin{{tabular}}{{{cols}}}\n\\toprule\n" + " & ".join(tex(h) for h in head) + " \\\\\n\\midrule\n"
            + "".join(" & ".join(tex(x) for x in line) + " \\\\\n" for line in lines)
            + f"\\bottomrule\n\\end{{tabular}}{close}\n\\end{{table}}\n")
