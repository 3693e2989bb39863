// Scoring a segmentation against per-point ground truth (seg_score.h).
#include "seg_score.h"

#include <algorithm>

namespace mugshot::cli {

int FrameScore::covered() const {
  return static_cast<int>(std::count_if(
      objects.begin(), objects.end(),
      [](const ObjectScore& o) { return o.best_iou >= kCoveredIou; }));
}

double FrameScore::mean_iou() const {
  if (objects.empty()) return 0;
  double sum = 0;
  for (const ObjectScore& o : objects) sum += o.best_iou;
  return sum / static_cast<double>(objects.size());
}

int FrameScore::over() const {
  return static_cast<int>(std::count_if(objects.begin(), objects.end(),
                                        [](const ObjectScore& o) { return o.over; }));
}

int FrameScore::under() const {
  return static_cast<int>(std::count_if(objects.begin(), objects.end(),
                                        [](const ObjectScore& o) { return o.under; }));
}

FrameScore ScoreSegmentation(const std::vector<int>& truth,
                             const std::vector<std::vector<int>>& segments) {
  FrameScore score;
  score.segments = static_cast<int>(segments.size());
  std::map<int, int> sizes;  // object id -> points
  for (int t : truth) {
    if (t > 0) ++sizes[t];
  }
  // inter[s][id]: points of segment s on object id; seg_size: its points
  // inside the frame.
  std::vector<std::map<int, int>> inter(segments.size());
  std::vector<int> seg_size(segments.size(), 0);
  for (std::size_t s = 0; s < segments.size(); ++s) {
    for (int i : segments[s]) {
      if (i < 0 || static_cast<std::size_t>(i) >= truth.size()) continue;
      ++seg_size[s];
      if (truth[i] > 0) ++inter[s][truth[i]];
    }
  }
  auto takes_part = [&](std::size_t s, int id) {
    auto it = inter[s].find(id);
    if (it == inter[s].end()) return false;
    return it->second >= kPartShare * sizes[id] &&
           it->second >= kPartShare * seg_size[s];
  };
  for (const auto& [id, n] : sizes) {
    ObjectScore o;
    o.id = id;
    o.points = n;
    int parts = 0;
    for (std::size_t s = 0; s < segments.size(); ++s) {
      auto it = inter[s].find(id);
      if (it == inter[s].end()) continue;
      const double iou =
          static_cast<double>(it->second) / (n + seg_size[s] - it->second);
      if (iou > o.best_iou) {
        o.best_iou = iou;
        o.best_segment = static_cast<int>(s);
      }
      if (takes_part(s, id)) ++parts;
    }
    o.over = parts >= 2;
    if (o.best_segment >= 0) {
      for (const auto& [other, m] : inter[o.best_segment]) {
        (void)m;
        if (other != id && takes_part(o.best_segment, other) &&
            takes_part(o.best_segment, id)) {
          o.under = true;
        }
      }
    }
    score.objects.push_back(o);
  }
  return score;
}

}  // namespace mugshot::cli
