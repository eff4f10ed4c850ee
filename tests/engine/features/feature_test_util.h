// Helpers shared by the encoder tests.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "engine/features/encoder.h"
#include "gtest/gtest.h"

namespace wentwrong::testing {

inline std::vector<const Episode*> Pointers(const std::vector<Episode>& all) {
  std::vector<const Episode*> out;
  for (const Episode& e : all) out.push_back(&e);
  return out;
}

// Index of the feature called `name`, or -1.
inline int FeatureIndex(const v1::FeatureSchema& schema,
                        const std::string& name) {
  for (int i = 0; i < schema.features_size(); ++i) {
    if (schema.features(i).name() == name) return i;
  }
  return -1;
}

// An encoder of `info`'s kind that leaves values unscaled (mean 0, scale 1),
// so that tests can check raw feature values.
inline std::unique_ptr<FeatureEncoder> RawEncoder(const v1::DatasetInfo& info,
                                                  const Episode& any) {
  auto schema = FitSchema(info, {&any});
  EXPECT_TRUE(schema.ok()) << schema.status();
  for (v1::FeatureSpec& spec : *schema->mutable_features()) {
    spec.set_mean(0);
    spec.set_scale(1);
  }
  auto encoder = FeatureEncoder::Create(*schema);
  EXPECT_TRUE(encoder.ok()) << encoder.status();
  return std::move(encoder).value();
}

}  // namespace wentwrong::testing
