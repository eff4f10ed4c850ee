// The sound classifier: OpenCV's RBF SVM (C and gamma by trainAuto) on
// standardised fragment features, and its model bundle.
#include <cmath>
#include <map>
#include <mutex>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/fusion/sound.h"
#include "opencv2/core.hpp"
#include "opencv2/ml.hpp"

namespace wentwrong::fusion {
namespace {

constexpr char kFormat[] = "wentwrong.model.v1";
constexpr char kSvmBlob[] = "svm";
constexpr char kSvmNode[] = "svm";
constexpr char kMean[] = "feature_mean";
constexpr char kScale[] = "feature_scale";
constexpr double kScaleFloor = 1e-6;

bool IsFinite(double v) { return std::isfinite(v); }

// The options as hyperparameters, by name.
std::map<std::string, double> OptionsToMap(const SoundOptions& o) {
  return {{"frame_seconds", o.frame_seconds},
          {"hop_seconds", o.hop_seconds},
          {"mel_bands", o.mel_bands},
          {"coefficients", o.coefficients},
          {"min_hz", o.min_hz},
          {"max_hz", o.max_hz},
          {"energy_threshold_dbfs", o.energy_threshold_dbfs},
          {"min_fragment_frames", o.min_fragment_frames}};
}

absl::StatusOr<SoundOptions> OptionsFromBundle(const v1::ModelBundle& b) {
  const auto& h = b.hyperparameters();
  auto get = [&](const char* name) -> absl::StatusOr<double> {
    auto it = h.find(name);
    if (it == h.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("hyperparameters.", name, ": missing"));
    }
    return it->second;
  };
  auto get_int = [&](const char* name) -> absl::StatusOr<int> {
    absl::StatusOr<double> v = get(name);
    if (!v.ok()) return v.status();
    if (!(*v >= 0 && *v <= 1e6) || *v != std::floor(*v)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "hyperparameters.", name, ": ", *v, " is not a small count"));
    }
    return static_cast<int>(*v);
  };
  SoundOptions o;
  absl::StatusOr<double> d;
  absl::StatusOr<int> i;
  if (!(d = get("frame_seconds")).ok()) return d.status();
  o.frame_seconds = *d;
  if (!(d = get("hop_seconds")).ok()) return d.status();
  o.hop_seconds = *d;
  if (!(i = get_int("mel_bands")).ok()) return i.status();
  o.mel_bands = *i;
  if (!(i = get_int("coefficients")).ok()) return i.status();
  o.coefficients = *i;
  if (!(d = get("min_hz")).ok()) return d.status();
  o.min_hz = *d;
  if (!(d = get("max_hz")).ok()) return d.status();
  o.max_hz = *d;
  if (!(d = get("energy_threshold_dbfs")).ok()) return d.status();
  o.energy_threshold_dbfs = *d;
  if (!(i = get_int("min_fragment_frames")).ok()) return i.status();
  o.min_fragment_frames = *i;
  absl::Status valid = ValidateSoundOptions(o);
  if (!valid.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hyperparameters.", valid.message()));
  }
  return o;
}

absl::StatusOr<std::vector<float>> VectorParameter(const v1::ModelBundle& b,
                                                   const char* name,
                                                   size_t length) {
  auto it = b.parameters().find(name);
  if (it == b.parameters().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("parameters.", name, ": missing"));
  }
  const v1::Tensor& t = it->second;
  if (t.shape_size() != 1 || t.shape(0) != static_cast<int64_t>(length) ||
      t.values_size() != static_cast<int>(length)) {
    return absl::InvalidArgumentError(
        absl::StrCat("parameters.", name, ": ", t.values_size(),
                     " values, expected shape [", length, "]"));
  }
  std::vector<float> v(t.values().begin(), t.values().end());
  for (size_t k = 0; k < v.size(); ++k) {
    if (!IsFinite(v[k])) {
      return absl::InvalidArgumentError(
          absl::StrCat("parameters.", name, "[", k, "]: not finite"));
    }
  }
  return v;
}

v1::Tensor ToTensor(const std::vector<float>& v) {
  v1::Tensor t;
  t.add_shape(static_cast<int64_t>(v.size()));
  t.mutable_values()->Add(v.begin(), v.end());
  return t;
}

}  // namespace

absl::Status ValidateSoundOptions(const SoundOptions& o) {
  if (!(o.frame_seconds > 0 && o.frame_seconds <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame_seconds: ", o.frame_seconds, " is not in (0, 1]"));
  }
  if (!(o.hop_seconds > 0 && o.hop_seconds <= o.frame_seconds)) {
    return absl::InvalidArgumentError(
        absl::StrCat("hop_seconds: ", o.hop_seconds, " is not in (0, ",
                     o.frame_seconds, "] (the frame length)"));
  }
  if (o.mel_bands < 1 || o.mel_bands > 128) {
    return absl::InvalidArgumentError(
        absl::StrCat("mel_bands: ", o.mel_bands, " is not in [1, 128]"));
  }
  if (o.coefficients < 1 || o.coefficients > o.mel_bands) {
    return absl::InvalidArgumentError(
        absl::StrCat("coefficients: ", o.coefficients, " is not in [1, ",
                     o.mel_bands, "] (mel_bands)"));
  }
  if (!(o.min_hz >= 0 && o.min_hz < o.max_hz && IsFinite(o.max_hz))) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_hz, max_hz: ", o.min_hz, ", ", o.max_hz,
                     " do not make a band (0 <= min_hz < max_hz, finite)"));
  }
  if (!IsFinite(o.energy_threshold_dbfs)) {
    return absl::InvalidArgumentError("energy_threshold_dbfs: not finite");
  }
  if (o.min_fragment_frames < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "min_fragment_frames: ", o.min_fragment_frames, " is below 1"));
  }
  return absl::OkStatus();
}

struct SoundClassifier::Impl {
  SoundOptions options;
  std::vector<float> mean, scale;
  cv::Ptr<cv::ml::SVM> svm;
  std::map<std::string, double> metrics;
  // OpenCV does not document SVM::predict as safe for concurrent callers,
  // so calls are serialised; a prediction costs microseconds.
  mutable std::mutex predict_mu;
};

SoundClassifier::SoundClassifier(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}
SoundClassifier::~SoundClassifier() = default;

const SoundOptions& SoundClassifier::options() const { return impl_->options; }

void SoundClassifier::set_metric(const std::string& name, double value) {
  impl_->metrics[name] = value;
}

absl::StatusOr<std::unique_ptr<SoundClassifier>> SoundClassifier::Train(
    const std::vector<SoundExample>& examples, const SoundOptions& options,
    const SoundTrainOptions& train_options) {
  if (absl::Status s = ValidateSoundOptions(options); !s.ok()) return s;
  if (examples.empty()) {
    return absl::InvalidArgumentError("examples: none");
  }
  if (train_options.folds < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("folds: ", train_options.folds, " is below 2"));
  }
  const size_t dims = examples[0].features.size();
  if (dims == 0) {
    return absl::InvalidArgumentError("examples[0].features: empty");
  }
  int drops = 0, egos = 0;
  cv::Mat samples(static_cast<int>(examples.size()), static_cast<int>(dims),
                  CV_32F);
  cv::Mat responses(static_cast<int>(examples.size()), 1, CV_32S);
  for (size_t i = 0; i < examples.size(); ++i) {
    const SoundExample& e = examples[i];
    if (e.features.size() != dims) {
      return absl::InvalidArgumentError(
          absl::StrCat("examples[", i, "].features: ", e.features.size(),
                       " values, examples[0] has ", dims));
    }
    if (e.label == v1::SOUND_CLASS_DROP) {
      ++drops;
    } else if (e.label == v1::SOUND_CLASS_EGO_NOISE) {
      ++egos;
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "examples[", i, "].label: ", v1::SoundClass_Name(e.label),
          ", not DROP or EGO_NOISE"));
    }
    for (size_t k = 0; k < dims; ++k) {
      if (!IsFinite(e.features[k])) {
        return absl::InvalidArgumentError(
            absl::StrCat("examples[", i, "].features[", k, "]: not finite"));
      }
      samples.at<float>(static_cast<int>(i), static_cast<int>(k)) =
          e.features[k];
    }
    responses.at<int>(static_cast<int>(i)) = e.label;
  }
  if (drops == 0 || egos == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("examples: ", drops, " DROP and ", egos,
                     " EGO_NOISE; both classes are needed"));
  }

  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->mean.assign(dims, 0.0f);
  impl->scale.assign(dims, 0.0f);
  for (size_t k = 0; k < dims; ++k) {
    double sum = 0.0, sq = 0.0;
    for (int i = 0; i < samples.rows; ++i) {
      const double v = samples.at<float>(i, static_cast<int>(k));
      sum += v;
      sq += v * v;
    }
    const double mu = sum / samples.rows;
    const double sd = std::sqrt(std::max(0.0, sq / samples.rows - mu * mu));
    impl->mean[k] = static_cast<float>(mu);
    impl->scale[k] = static_cast<float>(std::max(sd, kScaleFloor));
    for (int i = 0; i < samples.rows; ++i) {
      float& v = samples.at<float>(i, static_cast<int>(k));
      v = (v - impl->mean[k]) / impl->scale[k];
    }
  }

  impl->svm = cv::ml::SVM::create();
  impl->svm->setType(cv::ml::SVM::C_SVC);
  impl->svm->setKernel(cv::ml::SVM::RBF);
  impl->svm->setTermCriteria(cv::TermCriteria(
      cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, 10000, 1e-6));
  cv::Ptr<cv::ml::TrainData> data =
      cv::ml::TrainData::create(samples, cv::ml::ROW_SAMPLE, responses);
  try {
    // trainAuto shuffles the folds with OpenCV's thread-local RNG.
    cv::theRNG().state = train_options.seed == 0 ? 1 : train_options.seed;
    if (!impl->svm->trainAuto(data, train_options.folds)) {
      return absl::InternalError("the SVM did not train");
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("SVM training: ", e.what()));
  }
  return std::unique_ptr<SoundClassifier>(new SoundClassifier(std::move(impl)));
}

v1::SoundClass SoundClassifier::Classify(
    std::span<const float> features) const {
  const Impl& m = *impl_;
  const size_t dims = m.mean.size();
  cv::Mat x(1, static_cast<int>(dims), CV_32F);
  for (size_t k = 0; k < dims; ++k) {
    const float v = k < features.size() ? features[k] : m.mean[k];
    x.at<float>(0, static_cast<int>(k)) =
        IsFinite(v) ? (v - m.mean[k]) / m.scale[k] : 0.0f;
  }
  float label = 0.0f;
  {
    std::lock_guard<std::mutex> lock(m.predict_mu);
    label = m.svm->predict(x);
  }
  return static_cast<int>(label) == v1::SOUND_CLASS_DROP
             ? v1::SOUND_CLASS_DROP
             : v1::SOUND_CLASS_EGO_NOISE;
}

v1::ModelBundle SoundClassifier::ToBundle() const {
  const Impl& m = *impl_;
  v1::ModelBundle bundle;
  bundle.set_format(kFormat);
  bundle.set_engine(kSoundBundleEngine);
  for (const auto& [name, value] : OptionsToMap(m.options)) {
    (*bundle.mutable_hyperparameters())[name] = value;
  }
  (*bundle.mutable_hyperparameters())["svm_c"] = m.svm->getC();
  (*bundle.mutable_hyperparameters())["svm_gamma"] = m.svm->getGamma();
  (*bundle.mutable_parameters())[kMean] = ToTensor(m.mean);
  (*bundle.mutable_parameters())[kScale] = ToTensor(m.scale);
  cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY |
                                 cv::FileStorage::FORMAT_YAML);
  fs << kSvmNode << "{";
  m.svm->write(fs);
  fs << "}";
  (*bundle.mutable_blobs())[kSvmBlob] = fs.releaseAndGetString();
  for (const auto& [name, value] : m.metrics) {
    (*bundle.mutable_provenance()->mutable_metrics())[name] = value;
  }
  return bundle;
}

absl::StatusOr<std::unique_ptr<SoundClassifier>> SoundClassifier::FromBundle(
    const v1::ModelBundle& bundle) {
  if (bundle.engine() != kSoundBundleEngine) {
    return absl::InvalidArgumentError(
        absl::StrCat("engine: \"", bundle.engine(), "\", expected \"",
                     kSoundBundleEngine, "\""));
  }
  auto impl = std::make_unique<Impl>();
  absl::StatusOr<SoundOptions> options = OptionsFromBundle(bundle);
  if (!options.ok()) return options.status();
  impl->options = *options;
  const size_t dims = 2 * static_cast<size_t>(options->coefficients) + 1;
  absl::StatusOr<std::vector<float>> mean =
      VectorParameter(bundle, kMean, dims);
  if (!mean.ok()) return mean.status();
  absl::StatusOr<std::vector<float>> scale =
      VectorParameter(bundle, kScale, dims);
  if (!scale.ok()) return scale.status();
  for (size_t k = 0; k < dims; ++k) {
    if (!((*scale)[k] > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "parameters.", kScale, "[", k, "]: ", (*scale)[k], " is not > 0"));
    }
  }
  impl->mean = std::move(*mean);
  impl->scale = std::move(*scale);
  auto blob = bundle.blobs().find(kSvmBlob);
  if (blob == bundle.blobs().end() || blob->second.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("blobs.", kSvmBlob, ": missing"));
  }
  try {
    cv::FileStorage fs(blob->second,
                       cv::FileStorage::READ | cv::FileStorage::MEMORY);
    cv::FileNode node = fs[kSvmNode];
    if (!fs.isOpened() || node.empty() || !node.isMap()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "blobs.", kSvmBlob, ": no \"", kSvmNode, "\" map in the SVM data"));
    }
    impl->svm = cv::ml::SVM::create();
    impl->svm->read(node);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "blobs.", kSvmBlob, ": does not parse as an OpenCV SVM: ", e.what()));
  }
  if (!impl->svm->isTrained() || impl->svm->getSupportVectors().empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("blobs.", kSvmBlob, ": the SVM is not trained"));
  }
  if (impl->svm->getVarCount() != static_cast<int>(dims)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "blobs.", kSvmBlob, ": the SVM takes ", impl->svm->getVarCount(),
        " features, the options make ", dims));
  }
  if (impl->svm->getType() != cv::ml::SVM::C_SVC) {
    return absl::InvalidArgumentError(
        absl::StrCat("blobs.", kSvmBlob, ": not a C_SVC classifier"));
  }
  for (const auto& [name, value] : bundle.provenance().metrics()) {
    impl->metrics[name] = value;
  }
  return std::unique_ptr<SoundClassifier>(new SoundClassifier(std::move(impl)));
}

}  // namespace wentwrong::fusion
