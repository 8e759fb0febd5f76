"""The reproduction report: studies, caching and the self-contained HTML page."""

from pdav.report.build import ReproduceResult, reproduce
from pdav.report.model import Figure, Finding, Row, Section

__all__ = ["Figure", "Finding", "Row", "Section", "ReproduceResult", "reproduce"]
