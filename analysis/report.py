"""``report.pdf``: typeset text and tables (reportlab) with the vector figures merged in (pypdf).

reportlab lays out the pages and typesets every table as real PDF text; each
figure gets a reserved slot of its aspect ratio, and afterwards the figure's
own matplotlib PDF page is merged into the slot, so figures stay vector with
searchable text. No TeX installation is needed.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

from pypdf import PdfReader, PdfWriter, Transformation
from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import cm
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.pdfgen.canvas import Canvas
from reportlab.platypus import (
    Flowable,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

FIGURE_WIDTH = 16 * cm
MARK_COLOUR = colors.HexColor("#b00020")
"""The red of the SIMULATED DATA banner and page header."""
WRAP_CHARACTERS = 70
"""A cell longer than this wraps (two-column tables)."""
FONT = "DejaVuSans"
"""The report's font: matplotlib's DejaVu Sans (it has τ, η and ×), embedded as TrueType."""


@dataclass(frozen=True)
class Section:
    """A heading with paragraphs, tables (header row first, bold flags per row) and figures."""

    heading: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[tuple[str, list[list[str]], list[bool]], ...] = ()
    figures: tuple[tuple[str, Path], ...] = ()


@dataclass
class _Slot:
    pdf: Path
    page: int = -1
    x: float = 0.0
    y: float = 0.0
    width: float = 0.0
    height: float = 0.0


class _FigureSlot(Flowable):
    """Empty space of the figure's size that records where on which page it landed."""

    def __init__(self, slot: _Slot, width: float, height: float) -> None:
        super().__init__()
        self.slot, self.width, self.height = slot, width, height

    def wrap(self, available_width: float, available_height: float) -> tuple[float, float]:
        return self.width, self.height

    def draw(self) -> None:
        x, y = self.canv.absolutePosition(0, 0)
        self.slot.page = self.canv.getPageNumber() - 1
        self.slot.x, self.slot.y, self.slot.width, self.slot.height = x, y, self.width, self.height


def build_report(
    path: Path, title: str, sections: list[Section], *, mark: str | None = None
) -> Path:
    """Typeset ``sections`` into ``path`` (a PDF) and return it.

    ``mark`` (``SIMULATED DATA: ...``) is printed in red under the title, and its first
    words (before a colon) at the top of every page.
    """
    _register_fonts()
    styles = getSampleStyleSheet()
    for name in ("Title", "Heading2"):
        styles[name].fontName = f"{FONT}-Bold"
    body = ParagraphStyle(
        "body", parent=styles["BodyText"], fontName=FONT, fontSize=9.5, leading=12.5
    )
    caption = ParagraphStyle(
        "caption", parent=body, fontSize=8.5, textColor=colors.HexColor("#333333")
    )
    story: list[Flowable] = [Paragraph(_escape(title), styles["Title"])]
    if mark:
        banner = ParagraphStyle(
            "mark", parent=body, fontName=f"{FONT}-Bold", fontSize=11, leading=14,
            textColor=MARK_COLOUR, borderColor=MARK_COLOUR, borderWidth=1, borderPadding=6,
        )  # fmt: skip
        story += [Paragraph(_escape(mark), banner), Spacer(1, 12)]
    slots: list[_Slot] = []
    for section in sections:
        lead_in: list[Flowable] = [Paragraph(_escape(section.heading), styles["Heading2"])]
        lead_in += [Paragraph(markup(p), body) for p in section.paragraphs]
        blocks: list[list[Flowable]] = []
        for table_caption, rows, bold in section.tables:
            blocks.append(
                [
                    Paragraph(_escape(table_caption), caption),
                    Spacer(1, 3),
                    _booktabs(rows, bold),
                    Spacer(1, 8),
                ]
            )
        for figure_caption, pdf in section.figures:
            box = PdfReader(pdf).pages[0].mediabox
            width = min(FIGURE_WIDTH, float(box.width))
            slot = _Slot(pdf)
            slots.append(slot)
            height = width * float(box.height) / float(box.width)
            blocks.append(
                [
                    _FigureSlot(slot, width, height),
                    Spacer(1, 3),
                    Paragraph(_escape(figure_caption), caption),
                    Spacer(1, 8),
                ]
            )
        # A heading and its text never end a page without the section's first table or figure.
        first, rest = (blocks[0], blocks[1:]) if blocks else ([], [])
        story.append(KeepTogether(lead_in + first))
        story += [KeepTogether(block) for block in rest]
    buffer = io.BytesIO()
    document = SimpleDocTemplate(
        buffer,
        pagesize=A4,
        title=title,
        leftMargin=2 * cm,
        rightMargin=2 * cm,
        topMargin=2 * cm,
        bottomMargin=2 * cm,
    )
    header = mark.split(":")[0] if mark else None

    def stamp_page(canvas: Canvas, _: object) -> None:
        if header:
            canvas.saveState()
            canvas.setFont(f"{FONT}-Bold", 9)
            canvas.setFillColor(MARK_COLOUR)
            canvas.drawCentredString(A4[0] / 2, A4[1] - 1.2 * cm, header)
            canvas.restoreState()

    document.build(story, onFirstPage=stamp_page, onLaterPages=stamp_page)
    buffer.seek(0)
    writer = PdfWriter(clone_from=PdfReader(buffer))
    for slot in slots:
        figure = PdfReader(slot.pdf).pages[0]
        scale = slot.width / float(figure.mediabox.width)
        placed = Transformation().translate(
            -float(figure.mediabox.left), -float(figure.mediabox.bottom)
        )
        placed = placed.scale(scale, scale).translate(slot.x, slot.y)
        writer.pages[slot.page].merge_transformed_page(figure, placed)
    with path.open("wb") as handle:
        writer.write(handle)
    return path


def _booktabs(rows: list[list[str]], bold: list[bool]) -> Table:
    """A table with top, mid and bottom rules only (booktabs style).

    A two-column table with a long cell (the provenance) wraps its second column.
    """
    cells: list[list[str | Paragraph]] = [list(row) for row in rows]
    widths: list[float] | None = None
    if len(rows[0]) == 2 and any(len(row[1]) > WRAP_CHARACTERS for row in rows):
        wrapped = ParagraphStyle("cell", fontName=FONT, fontSize=8.5, leading=10.5)
        cells = [[row[0], Paragraph(_escape(row[1]), wrapped)] for row in rows]
        widths = [3.6 * cm, FIGURE_WIDTH + 1 * cm - 3.6 * cm]
    table = Table(cells, hAlign="LEFT", repeatRows=1, colWidths=widths)
    style = [
        ("FONT", (0, 0), (-1, -1), FONT, 8.5),
        ("FONT", (0, 0), (-1, 0), f"{FONT}-Oblique", 8.5),
        ("LINEABOVE", (0, 0), (-1, 0), 1.0, colors.black),
        ("LINEBELOW", (0, 0), (-1, 0), 0.5, colors.black),
        ("LINEBELOW", (0, -1), (-1, -1), 1.0, colors.black),
        ("ALIGN", (1, 0), (-1, -1), "CENTER"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
    ]
    style += [
        ("FONT", (0, i + 1), (-1, i + 1), f"{FONT}-Bold", 8.5) for i, b in enumerate(bold) if b
    ]
    table.setStyle(TableStyle(style))
    return table


def _register_fonts() -> None:
    if FONT in pdfmetrics.getRegisteredFontNames():
        return
    import matplotlib

    folder = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    faces = {
        FONT: "DejaVuSans.ttf",
        f"{FONT}-Bold": "DejaVuSans-Bold.ttf",
        f"{FONT}-Oblique": "DejaVuSans-Oblique.ttf",
    }
    for name, file in faces.items():
        pdfmetrics.registerFont(TTFont(name, str(folder / file)))
    pdfmetrics.registerFontFamily(FONT, normal=FONT, bold=f"{FONT}-Bold", italic=f"{FONT}-Oblique")


def markup(text: str) -> str:
    """Escaped paragraph text with Markdown italics (``*F*``) as reportlab's ``<i>``.

    A subscript written right after an italic symbol (``*p*Holm``, ``*d*z``,
    ``*M*diff``, ``*r*rb``) is set as a subscript.
    """
    italic = re.sub(r"\*([^*\s][^*]*?)\*", r"<i>\1</i>", _escape(text))
    return re.sub(r"</i>(Holm|diff|rb|z)\b", r"</i><sub>\1</sub>", italic)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
