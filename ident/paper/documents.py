"""The paper's Table 2 models as documents, with their signs restored and scored on the data."""

from __future__ import annotations

from ident.documents import source_document
from ident.models.document import ModelDocument, PaperReference
from ident.models.transfer_function import TransferFunction
from ident.paper.table2 import CITATION, PaperFormula, paper_formulas
from ident.source import DataSource


def paper_model(formula: PaperFormula) -> TransferFunction:
    """A Table 2 model with its signs restored."""
    num, den = formula.coefficients(formula.restored_signs())
    return TransferFunction(num, den, formula.delay_s)


def paper_document(formula: PaperFormula, source: DataSource) -> ModelDocument:
    """A Table 2 model as a document, scored on ``source``."""
    slots = formula.open_sign_slots()
    signs = ", ".join(
        f"s^{formula.numerator[i].power}: {'+' if sign > 0 else '−'}"
        for i, sign in zip(slots, formula.restored_signs(), strict=True)
    )
    reference = PaperReference(
        citation=CITATION,
        table="Table 2; Table A6" if formula.tank == "lox" else "Table 2; Table A7",
        extracted_text=formula.text,
        restored_signs=f"numerator signs restored from the Appendix-B phases ({signs})",
        printed_R_pct=formula.printed_R_pct,
        printed_r_sigma_pct=formula.printed_r_sigma_pct,
    )
    return source_document(paper_model(formula), source, formula.tank, formula.channel, reference=reference)


def paper_documents(source: DataSource) -> list[ModelDocument]:
    """The paper's reference models of the channels that ``source`` has (all 12 for the shipped
    data), scored on ``source``."""
    present = set(source.channels())
    return [paper_document(f, source) for f in paper_formulas() if (f.tank, f.channel) in present]
