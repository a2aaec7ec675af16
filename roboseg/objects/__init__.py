"""Part-labelled object descriptions and the digital twin's object library."""

from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec

__all__ = ["ConvexPiece", "ObjectSpec", "PartSpec"]
