"""The reproduction report: studies, caching and the self-contained HTML page."""

from pdav.report.model import Figure, Finding, Row, Section
from pdav.report.reproduce import ReproduceResult, reproduce

__all__ = ["Figure", "Finding", "Row", "Section", "ReproduceResult", "reproduce"]
