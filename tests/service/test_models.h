// The model set that service tests run against: trained once per build on
// a small simulated data set, written as a real model set version and
// loaded the way wentwrongd loads it.
#pragma once

#include <filesystem>
#include <memory>

#include "engine/data/dataset.h"
#include "service/serving_models.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::testing {

// A folder in the temporary directory holding default/<version>/
// (MANIFEST, lstm.pb, hmm.pb, crf-lbfgs.pb, crf-arow.pb and detector.pb, the
// nominal detector). The engines are trained briefly (well under a second
// in all) on TrainingEpisodes(): good enough to tell the causes of the
// sample episodes apart, not to reproduce the paper's scores. The first
// test process of a build that needs them trains them; the others, of every
// test program of the build (ctest runs every test in a process of its
// own), load them, so the folder stays after the process exits and is
// shared: copy it before changing anything in it.
const std::filesystem::path& TestModelRoot();

// The version under TestModelRoot(), loaded with model::LoadModelSet and
// ServingModelSet::Create. Shared; immutable.
std::shared_ptr<const service::ServingModelSet> TestModels();

// The episodes the test models were trained on: 30 simulated episodes,
// seed 7 (DIS 10, LOC 7, tower 7, 2 purely safe ones per scenario).
const Dataset& TrainingEpisodes();

// The IdentifyRequest of `episode`: start.episode_id is its id, the
// observations are its steps'; no plan events (the observations carry the
// action).
v1::IdentifyRequest IdentifyRequestFor(const Episode& episode);

// data/sample (9 episodes of every scenario and cause) read with
// ReadDataset.
const Dataset& SampleEpisodes();

}  // namespace wentwrong::testing
