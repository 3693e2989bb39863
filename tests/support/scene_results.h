// Comparison of two RecognizeScene results for the tests that run the same
// frame on one thread and on several (parallel_test under TSan,
// recognition_test on the real milk scene): the parallel run must give what
// one thread gives, object by object, in the same order.
#pragma once

#include <gtest/gtest.h>

#include <cstddef>

#include "mugshot/core/pipeline.h"

namespace mugshot::testing {

// Same objects in the same order: pixels, VFH, label, confidence and the
// plane-aligned box. `threads` names the parallel run in failures.
inline void ExpectSameSceneResult(const SceneResult& serial,
                                  const SceneResult& parallel, int threads) {
  ASSERT_EQ(parallel.objects.size(), serial.objects.size()) << threads;
  for (std::size_t i = 0; i < serial.objects.size(); ++i) {
    const ObjectResult& a = serial.objects[i];
    const ObjectResult& b = parallel.objects[i];
    EXPECT_EQ(a.indices, b.indices) << threads << " threads, object " << i;
    EXPECT_EQ(a.descriptor.vfh, b.descriptor.vfh) << threads << " " << i;
    EXPECT_EQ(a.recognition.label, b.recognition.label) << threads << " " << i;
    EXPECT_EQ(a.recognition.confidence, b.recognition.confidence)
        << threads << " " << i;
    EXPECT_EQ(a.plane_box.extents, b.plane_box.extents) << threads << " " << i;
  }
}

}  // namespace mugshot::testing
