// visual_odom's rclcpp: the subset of rclcpp's API that the README lists, implemented over rcl
// (the C client library rclcpp itself is built on) from the ros-jazzy wheels. There is no rclcpp
// in the package registries; what is not declared here fails to compile ("has no member named"),
// never to link. Messages are the wheels' own C++ types (`#include <sensor_msgs/msg/image.hpp>`).
#ifndef VISUAL_ODOM_RCLCPP_RCLCPP_HPP_
#define VISUAL_ODOM_RCLCPP_RCLCPP_HPP_

#include <rcl/rcl.h>

#include <atomic>
#include <builtin_interfaces/msg/time.hpp>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <rosidl_runtime_cpp/traits.hpp>
#include <rosidl_typesupport_cpp/message_type_support.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace rclcpp {

class Node;

// ---------------------------------------------------------------- time
class Duration {
 public:
  Duration(int32_t seconds, uint32_t nanoseconds)
      : ns_(static_cast<int64_t>(seconds) * 1000000000LL + nanoseconds) {}
  template <class Rep, class Period>
  Duration(std::chrono::duration<Rep, Period> d)  // NOLINT: implicit, as rclcpp's
      : ns_(std::chrono::duration_cast<std::chrono::nanoseconds>(d).count()) {}
  static Duration from_seconds(double seconds) { return Duration(std::chrono::nanoseconds(static_cast<int64_t>(seconds * 1e9))); }
  static Duration from_nanoseconds(int64_t ns) { return Duration(std::chrono::nanoseconds(ns)); }
  double seconds() const { return static_cast<double>(ns_) * 1e-9; }
  int64_t nanoseconds() const { return ns_; }
  std::chrono::nanoseconds to_chrono() const { return std::chrono::nanoseconds(ns_); }
  Duration operator+(const Duration& o) const { return from_nanoseconds(ns_ + o.ns_); }
  Duration operator-(const Duration& o) const { return from_nanoseconds(ns_ - o.ns_); }
  bool operator<(const Duration& o) const { return ns_ < o.ns_; }
  bool operator>(const Duration& o) const { return ns_ > o.ns_; }
  bool operator<=(const Duration& o) const { return ns_ <= o.ns_; }
  bool operator>=(const Duration& o) const { return ns_ >= o.ns_; }
  bool operator==(const Duration& o) const { return ns_ == o.ns_; }
  bool operator!=(const Duration& o) const { return ns_ != o.ns_; }

 private:
  int64_t ns_;
};

/// System time (RCL_SYSTEM_TIME), as a node's clock gives it without use_sim_time.
class Time {
 public:
  Time() : ns_(0) {}
  Time(int32_t seconds, uint32_t nanoseconds)
      : ns_(static_cast<int64_t>(seconds) * 1000000000LL + nanoseconds) {}
  explicit Time(int64_t nanoseconds) : ns_(nanoseconds) {}
  Time(const builtin_interfaces::msg::Time& stamp)  // NOLINT: implicit, as rclcpp's
      : Time(stamp.sec, stamp.nanosec) {}
  operator builtin_interfaces::msg::Time() const {  // NOLINT: implicit, as rclcpp's
    builtin_interfaces::msg::Time stamp;
    int64_t sec = ns_ / 1000000000LL, nsec = ns_ % 1000000000LL;
    if (nsec < 0) { sec -= 1; nsec += 1000000000LL; }
    stamp.sec = static_cast<int32_t>(sec);
    stamp.nanosec = static_cast<uint32_t>(nsec);
    return stamp;
  }
  double seconds() const { return static_cast<double>(ns_) * 1e-9; }
  int64_t nanoseconds() const { return ns_; }
  Duration operator-(const Time& o) const { return Duration::from_nanoseconds(ns_ - o.ns_); }
  Time operator+(const Duration& d) const { return Time(ns_ + d.nanoseconds()); }
  Time operator-(const Duration& d) const { return Time(ns_ - d.nanoseconds()); }
  bool operator<(const Time& o) const { return ns_ < o.ns_; }
  bool operator>(const Time& o) const { return ns_ > o.ns_; }
  bool operator<=(const Time& o) const { return ns_ <= o.ns_; }
  bool operator>=(const Time& o) const { return ns_ >= o.ns_; }
  bool operator==(const Time& o) const { return ns_ == o.ns_; }
  bool operator!=(const Time& o) const { return ns_ != o.ns_; }

 private:
  int64_t ns_;
};

class Clock {
 public:
  using SharedPtr = std::shared_ptr<Clock>;
  Time now() const;
};

// ---------------------------------------------------------------- logging
class Logger {
 public:
  explicit Logger(std::string name) : name_(std::move(name)) {}
  const char* get_name() const { return name_.c_str(); }
  Logger get_child(const std::string& suffix) const { return Logger(name_ + "." + suffix); }

 private:
  std::string name_;
};

Logger get_logger(const std::string& name);

namespace detail {
enum class Severity { Debug = 10, Info = 20, Warn = 30, Error = 40, Fatal = 50 };
bool enabled(Severity severity);
void log(Severity severity, const Logger& logger, const std::string& message);
std::string format(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
bool throttle(int64_t* last_ns, int64_t now_ns, double period_ms);
}  // namespace detail

// ---------------------------------------------------------------- context and init
/// One rcl context (a DDS participant). The global default one is what rclcpp::init starts.
class Context {
 public:
  using SharedPtr = std::shared_ptr<Context>;
  Context();
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  void init(int argc, char const* const* argv);
  /// Initialised, not shut down, and no SIGINT/SIGTERM arrived.
  bool is_valid() const;
  bool shutdown(const std::string& reason = "");
  rcl_context_t* get_rcl_context();
  /// `--ros-args -p name:=value` pairs given to init.
  const std::map<std::string, std::string>& parameter_overrides() const { return overrides_; }

 private:
  rcl_context_t context_;
  rcl_init_options_t options_;
  bool initialised_ = false;
  bool shut_down_ = false;
  std::map<std::string, std::string> overrides_;
  mutable std::mutex mutex_;
};

namespace contexts {
Context::SharedPtr get_global_default_context();
}

void init(int argc, char const* const* argv);
bool ok(Context::SharedPtr context = nullptr);
bool shutdown(Context::SharedPtr context = nullptr, const std::string& reason = "user called rclcpp::shutdown()");
void sleep_for(std::chrono::nanoseconds duration, Context::SharedPtr context = nullptr);

namespace detail {
/// SIGINT and SIGTERM set a flag (async-signal-safe) that ok() and every spin loop check.
void install_signal_handlers();
bool signalled();
void check(rcl_ret_t ret, const char* what);
builtin_interfaces::msg::Time now_stamp();
}  // namespace detail

// ---------------------------------------------------------------- QoS
struct KeepLast {
  explicit KeepLast(size_t depth) : depth(depth) {}
  size_t depth;
};
struct KeepAll {};

class QoS {
 public:
  QoS(size_t depth);  // NOLINT: implicit, as rclcpp's: create_publisher<T>(topic, 10)
  QoS(const KeepLast& history);  // NOLINT
  QoS(const KeepAll& history);  // NOLINT
  QoS& keep_last(size_t depth);
  QoS& keep_all();
  QoS& reliable();
  QoS& best_effort();
  QoS& transient_local();
  QoS& durability_volatile();
  size_t depth() const { return profile_.depth; }
  const rmw_qos_profile_t& get_rmw_qos_profile() const { return profile_; }
  rmw_qos_profile_t& get_rmw_qos_profile() { return profile_; }

 protected:
  rmw_qos_profile_t profile_;
};

/// BEST_EFFORT, depth 5, volatile: rmw's sensor-data profile.
class SensorDataQoS : public QoS {
 public:
  SensorDataQoS();
};

/// RELIABLE, depth 10, volatile: rmw's default profile.
class SystemDefaultsQoS : public QoS {
 public:
  SystemDefaultsQoS();
};

// ---------------------------------------------------------------- entities
namespace detail {
/// The rcl node; entities keep it (and it keeps its context) alive until they are gone.
struct NodeHandle {
  rcl_node_t node;
  Context::SharedPtr context;
  ~NodeHandle();
};
}  // namespace detail

class PublisherBase {
 public:
  using SharedPtr = std::shared_ptr<PublisherBase>;
  virtual ~PublisherBase();
  PublisherBase(const PublisherBase&) = delete;
  PublisherBase& operator=(const PublisherBase&) = delete;
  const char* get_topic_name() const;
  size_t get_subscription_count() const;
  /// Until every reliable subscriber acknowledged what was published (false on timeout).
  bool wait_for_all_acked(std::chrono::milliseconds timeout = std::chrono::milliseconds(-1)) const;

 protected:
  PublisherBase(std::shared_ptr<detail::NodeHandle> node, const rosidl_message_type_support_t* type,
                const std::string& topic, const QoS& qos);
  void publish_message(const void* message);

 private:
  std::shared_ptr<detail::NodeHandle> node_;
  rcl_publisher_t publisher_;
};

template <class MessageT>
class Publisher : public PublisherBase {
 public:
  using SharedPtr = std::shared_ptr<Publisher<MessageT>>;
  Publisher(std::shared_ptr<detail::NodeHandle> node, const std::string& topic, const QoS& qos)
      : PublisherBase(std::move(node), rosidl_typesupport_cpp::get_message_type_support_handle<MessageT>(),
                      topic, qos) {}
  void publish(const MessageT& message) { publish_message(&message); }
  void publish(std::unique_ptr<MessageT> message) { publish_message(message.get()); }
};

class SubscriptionBase {
 public:
  using SharedPtr = std::shared_ptr<SubscriptionBase>;
  virtual ~SubscriptionBase();
  SubscriptionBase(const SubscriptionBase&) = delete;
  SubscriptionBase& operator=(const SubscriptionBase&) = delete;
  const char* get_topic_name() const;
  size_t get_publisher_count() const;
  rcl_subscription_t* get_subscription_handle() { return &subscription_; }
  /// Take one message if there is one and give it to the callback.
  virtual void take_and_dispatch() = 0;

 protected:
  SubscriptionBase(std::shared_ptr<detail::NodeHandle> node, const rosidl_message_type_support_t* type,
                   const std::string& topic, const QoS& qos);
  bool take(void* message);

 private:
  std::shared_ptr<detail::NodeHandle> node_;
  rcl_subscription_t subscription_;
};

namespace detail {
template <class>
inline constexpr bool always_false = false;

/// A student's callback, whichever of rclcpp's forms it takes, as one that takes a shared_ptr.
template <class MessageT, class CallbackT>
std::function<void(std::shared_ptr<MessageT>)> adapt_callback(CallbackT&& callback) {
  using F = std::decay_t<CallbackT>;
  F f(std::forward<CallbackT>(callback));
  if constexpr (std::is_invocable_v<F&, std::shared_ptr<MessageT>>) {
    return [f](std::shared_ptr<MessageT> m) mutable { f(std::move(m)); };
  } else if constexpr (std::is_invocable_v<F&, const MessageT&>) {
    return [f](std::shared_ptr<MessageT> m) mutable { f(*m); };
  } else if constexpr (std::is_invocable_v<F&, std::unique_ptr<MessageT>>) {
    return [f](std::shared_ptr<MessageT> m) mutable { f(std::make_unique<MessageT>(*m)); };
  } else {
    static_assert(always_false<F>,
                  "create_subscription: visual_odom's rclcpp takes callbacks of one argument: "
                  "T::SharedPtr, T::ConstSharedPtr, const T& or T::UniquePtr (lambda or std::bind)");
    return {};
  }
}
}  // namespace detail

template <class MessageT>
class Subscription : public SubscriptionBase {
 public:
  using SharedPtr = std::shared_ptr<Subscription<MessageT>>;
  Subscription(std::shared_ptr<detail::NodeHandle> node, const std::string& topic, const QoS& qos,
               std::function<void(std::shared_ptr<MessageT>)> callback)
      : SubscriptionBase(std::move(node), rosidl_typesupport_cpp::get_message_type_support_handle<MessageT>(),
                         topic, qos),
        callback_(std::move(callback)) {}
  void take_and_dispatch() override {
    auto message = std::make_shared<MessageT>();
    if (take(message.get())) callback_(std::move(message));
  }

 private:
  std::function<void(std::shared_ptr<MessageT>)> callback_;
};

/// A wall timer, run by the executor that spins its node (steady clock).
class TimerBase {
 public:
  using SharedPtr = std::shared_ptr<TimerBase>;
  TimerBase(std::chrono::nanoseconds period, std::function<void(TimerBase&)> callback);
  void cancel() { canceled_ = true; }
  bool is_canceled() const { return canceled_; }
  /// Start the period again from now (and un-cancel).
  void reset();
  std::chrono::nanoseconds time_until_trigger() const;
  /// Call the callback if it is due; true if it was.
  bool call_if_due();

 private:
  std::chrono::nanoseconds period_;
  std::function<void(TimerBase&)> callback_;
  std::chrono::steady_clock::time_point next_call_;
  std::atomic<bool> canceled_{false};
  mutable std::mutex mutex_;
};

// ---------------------------------------------------------------- parameters
/// A parameter's value as given by `--ros-args -p name:=value` or its declared default.
class Parameter {
 public:
  Parameter() = default;
  Parameter(std::string name, std::string value) : name_(std::move(name)), value_(std::move(value)) {}
  const std::string& get_name() const { return name_; }
  std::string value_to_string() const { return value_; }
  double as_double() const;
  int64_t as_int() const;
  bool as_bool() const;
  std::string as_string() const { return value_; }

 private:
  std::string name_, value_;
};

class NodeOptions {
 public:
  NodeOptions() = default;
  NodeOptions& context(Context::SharedPtr context) {
    context_ = std::move(context);
    return *this;
  }
  Context::SharedPtr context() const { return context_; }

 private:
  Context::SharedPtr context_;
};

namespace executors {
class SingleThreadedExecutor;
}

// ---------------------------------------------------------------- the node
class Node : public std::enable_shared_from_this<Node> {
 public:
  using SharedPtr = std::shared_ptr<Node>;
  using ConstSharedPtr = std::shared_ptr<const Node>;
  using WeakPtr = std::weak_ptr<Node>;
  using UniquePtr = std::unique_ptr<Node>;

  explicit Node(const std::string& node_name, const NodeOptions& options = NodeOptions());
  Node(const std::string& node_name, const std::string& namespace_, const NodeOptions& options = NodeOptions());
  virtual ~Node();
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;

  const char* get_name() const;
  const char* get_namespace() const;
  std::string get_fully_qualified_name() const;
  Logger get_logger() const { return logger_; }
  Clock::SharedPtr get_clock() const { return clock_; }
  Time now() const { return clock_->now(); }
  size_t count_publishers(const std::string& topic_name) const;
  size_t count_subscribers(const std::string& topic_name) const;

  template <class MessageT>
  typename Publisher<MessageT>::SharedPtr create_publisher(const std::string& topic_name, const QoS& qos) {
    static_assert(rosidl_generator_traits::is_message<MessageT>::value,
                  "create_publisher<T>: T must be a ROS 2 message type, e.g. geometry_msgs::msg::PointStamped");
    return std::make_shared<Publisher<MessageT>>(handle_, topic_name, qos);
  }

  template <class MessageT, class CallbackT>
  typename Subscription<MessageT>::SharedPtr create_subscription(const std::string& topic_name, const QoS& qos,
                                                                 CallbackT&& callback) {
    static_assert(rosidl_generator_traits::is_message<MessageT>::value,
                  "create_subscription<T>: T must be a ROS 2 message type, e.g. sensor_msgs::msg::Image");
    auto subscription = std::make_shared<Subscription<MessageT>>(
        handle_, topic_name, qos, detail::adapt_callback<MessageT>(std::forward<CallbackT>(callback)));
    add_subscription(subscription);
    return subscription;
  }

  template <class Rep, class Period, class CallbackT>
  TimerBase::SharedPtr create_wall_timer(std::chrono::duration<Rep, Period> period, CallbackT&& callback) {
    using F = std::decay_t<CallbackT>;
    F f(std::forward<CallbackT>(callback));
    std::function<void(TimerBase&)> call;
    if constexpr (std::is_invocable_v<F&>) {
      call = [f](TimerBase&) mutable { f(); };
    } else if constexpr (std::is_invocable_v<F&, TimerBase&>) {
      call = [f](TimerBase& timer) mutable { f(timer); };
    } else {
      static_assert(detail::always_false<F>, "create_wall_timer: the callback takes no argument (or TimerBase&)");
    }
    auto timer = std::make_shared<TimerBase>(std::chrono::duration_cast<std::chrono::nanoseconds>(period),
                                             std::move(call));
    add_timer(timer);
    return timer;
  }

  /// Like create_wall_timer (this node's clock is the system clock).
  template <class Rep, class Period, class CallbackT>
  TimerBase::SharedPtr create_timer(std::chrono::duration<Rep, Period> period, CallbackT&& callback) {
    return create_wall_timer(period, std::forward<CallbackT>(callback));
  }

  /// The value given with `--ros-args -p name:=value`, else the default.
  template <class T>
  T declare_parameter(const std::string& name, const T& default_value) {
    std::ostringstream text;
    if constexpr (std::is_same_v<T, bool>) {
      text << (default_value ? "true" : "false");
    } else {
      text << default_value;
    }
    auto found = context_->parameter_overrides().find(name);
    parameters_[name] = Parameter(name, found != context_->parameter_overrides().end() ? found->second : text.str());
    if constexpr (std::is_same_v<T, bool>) {
      return parameters_[name].as_bool();
    } else if constexpr (std::is_integral_v<T>) {
      return static_cast<T>(parameters_[name].as_int());
    } else if constexpr (std::is_floating_point_v<T>) {
      return static_cast<T>(parameters_[name].as_double());
    } else {
      return T(parameters_[name].as_string());
    }
  }
  Parameter get_parameter(const std::string& name) const;
  template <class T>
  bool get_parameter(const std::string& name, T& value) const {
    auto found = parameters_.find(name);
    if (found == parameters_.end()) return false;
    if constexpr (std::is_same_v<T, bool>) {
      value = found->second.as_bool();
    } else if constexpr (std::is_integral_v<T>) {
      value = static_cast<T>(found->second.as_int());
    } else if constexpr (std::is_floating_point_v<T>) {
      value = static_cast<T>(found->second.as_double());
    } else {
      value = T(found->second.as_string());
    }
    return true;
  }

 private:
  friend class executors::SingleThreadedExecutor;
  void add_subscription(const SubscriptionBase::SharedPtr& subscription);
  void add_timer(const TimerBase::SharedPtr& timer);
  /// What an executor waits on: the live entities (the student holds them; dropped ones are gone).
  void collect(std::vector<SubscriptionBase::SharedPtr>* subscriptions, std::vector<TimerBase::SharedPtr>* timers);

  Context::SharedPtr context_;
  std::shared_ptr<detail::NodeHandle> handle_;
  Logger logger_;
  Clock::SharedPtr clock_;
  std::mutex entities_mutex_;
  std::vector<std::weak_ptr<SubscriptionBase>> subscriptions_;
  std::vector<std::weak_ptr<TimerBase>> timers_;
  std::map<std::string, Parameter> parameters_;
};

// ---------------------------------------------------------------- executors
namespace executors {
class SingleThreadedExecutor {
 public:
  SingleThreadedExecutor();
  ~SingleThreadedExecutor();
  SingleThreadedExecutor(const SingleThreadedExecutor&) = delete;
  SingleThreadedExecutor& operator=(const SingleThreadedExecutor&) = delete;
  void add_node(Node::SharedPtr node);
  void remove_node(Node::SharedPtr node);
  /// Until rclcpp::shutdown(), a signal, or cancel().
  void spin();
  /// What is ready now, without waiting.
  void spin_some();
  /// Wait until something is ready (at most `timeout`; negative: no limit) and handle it.
  void spin_once(std::chrono::nanoseconds timeout = std::chrono::nanoseconds(-1));
  void cancel() { canceled_ = true; }

 private:
  bool context_ok() const;
  /// One wait of at most `timeout`; true if a callback ran.
  bool wait_and_dispatch(std::chrono::nanoseconds timeout);

  std::mutex mutex_;
  std::vector<Node::WeakPtr> nodes_;
  rcl_wait_set_t wait_set_;
  bool wait_set_ready_ = false;
  Context::SharedPtr context_;
  std::atomic<bool> canceled_{false};
};
}  // namespace executors

void spin(Node::SharedPtr node);
void spin_some(Node::SharedPtr node);

}  // namespace rclcpp

// ---------------------------------------------------------------- logging macros
#define VISUAL_ODOM_RCLCPP_LOG(severity, logger, ...)                                               \
  do {                                                                                               \
    if (::rclcpp::detail::enabled(severity)) {                                                       \
      ::rclcpp::detail::log(severity, (logger), ::rclcpp::detail::format(__VA_ARGS__));              \
    }                                                                                                \
  } while (0)
#define VISUAL_ODOM_RCLCPP_LOG_STREAM(severity, logger, stream)                                     \
  do {                                                                                               \
    if (::rclcpp::detail::enabled(severity)) {                                                       \
      std::stringstream visual_odom_stream_;                                                         \
      visual_odom_stream_ << stream;                                                                 \
      ::rclcpp::detail::log(severity, (logger), visual_odom_stream_.str());                          \
    }                                                                                                \
  } while (0)
#define VISUAL_ODOM_RCLCPP_LOG_ONCE(severity, logger, ...)                                          \
  do {                                                                                               \
    static std::atomic<bool> visual_odom_once_{false};                                               \
    if (!visual_odom_once_.exchange(true)) VISUAL_ODOM_RCLCPP_LOG(severity, logger, __VA_ARGS__);    \
  } while (0)
#define VISUAL_ODOM_RCLCPP_LOG_THROTTLE(severity, logger, clock, ms, ...)                           \
  do {                                                                                               \
    static int64_t visual_odom_last_ns_ = 0;                                                         \
    if (::rclcpp::detail::throttle(&visual_odom_last_ns_, (clock).now().nanoseconds(), (ms)))       \
      VISUAL_ODOM_RCLCPP_LOG(severity, logger, __VA_ARGS__);                                         \
  } while (0)

#define RCLCPP_DEBUG(logger, ...) VISUAL_ODOM_RCLCPP_LOG(::rclcpp::detail::Severity::Debug, logger, __VA_ARGS__)
#define RCLCPP_INFO(logger, ...) VISUAL_ODOM_RCLCPP_LOG(::rclcpp::detail::Severity::Info, logger, __VA_ARGS__)
#define RCLCPP_WARN(logger, ...) VISUAL_ODOM_RCLCPP_LOG(::rclcpp::detail::Severity::Warn, logger, __VA_ARGS__)
#define RCLCPP_ERROR(logger, ...) VISUAL_ODOM_RCLCPP_LOG(::rclcpp::detail::Severity::Error, logger, __VA_ARGS__)
#define RCLCPP_FATAL(logger, ...) VISUAL_ODOM_RCLCPP_LOG(::rclcpp::detail::Severity::Fatal, logger, __VA_ARGS__)
#define RCLCPP_DEBUG_STREAM(logger, s) VISUAL_ODOM_RCLCPP_LOG_STREAM(::rclcpp::detail::Severity::Debug, logger, s)
#define RCLCPP_INFO_STREAM(logger, s) VISUAL_ODOM_RCLCPP_LOG_STREAM(::rclcpp::detail::Severity::Info, logger, s)
#define RCLCPP_WARN_STREAM(logger, s) VISUAL_ODOM_RCLCPP_LOG_STREAM(::rclcpp::detail::Severity::Warn, logger, s)
#define RCLCPP_ERROR_STREAM(logger, s) VISUAL_ODOM_RCLCPP_LOG_STREAM(::rclcpp::detail::Severity::Error, logger, s)
#define RCLCPP_FATAL_STREAM(logger, s) VISUAL_ODOM_RCLCPP_LOG_STREAM(::rclcpp::detail::Severity::Fatal, logger, s)
#define RCLCPP_INFO_ONCE(logger, ...) VISUAL_ODOM_RCLCPP_LOG_ONCE(::rclcpp::detail::Severity::Info, logger, __VA_ARGS__)
#define RCLCPP_WARN_ONCE(logger, ...) VISUAL_ODOM_RCLCPP_LOG_ONCE(::rclcpp::detail::Severity::Warn, logger, __VA_ARGS__)
#define RCLCPP_INFO_THROTTLE(logger, clock, ms, ...) \
  VISUAL_ODOM_RCLCPP_LOG_THROTTLE(::rclcpp::detail::Severity::Info, logger, clock, ms, __VA_ARGS__)
#define RCLCPP_WARN_THROTTLE(logger, clock, ms, ...) \
  VISUAL_ODOM_RCLCPP_LOG_THROTTLE(::rclcpp::detail::Severity::Warn, logger, clock, ms, __VA_ARGS__)

#endif  // VISUAL_ODOM_RCLCPP_RCLCPP_HPP_
