#include "dsmloop/mapping/map.h"

namespace dsmloop {

Keyframe::Memory& Keyframe::Memory::operator+=(const Memory& o) {
  pyramid += o.pyramid;
  image += o.image;
  compact_image += o.compact_image;
  points += o.points;
  candidates += o.candidates;
  corners += o.corners;
  other += o.other;
  return *this;
}

Keyframe::Memory Keyframe::memory() const {
  Memory m;
  m.pyramid = pyramid.bytes();
  m.image = image.empty() ? 0 : image.total() * image.elemSize();
  m.compact_image = compact_image ? compact_image->bytes() : 0;
  m.points = points.capacity() * sizeof(MapPoint);
  m.candidates = candidates.capacity() * sizeof(CandidatePoint);
  m.corners = corners.capacity() * sizeof(KeyframeCorner);
  m.other = sizeof(Keyframe) + place_candidates.capacity() * sizeof(place_candidates[0]);
  return m;
}

}  // namespace dsmloop
